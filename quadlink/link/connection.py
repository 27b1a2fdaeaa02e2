"""MavConnection: one MAVLink 2 link over a raw socket, parsed with MAVLink.parse_buffer.

Why not mavutil: its recv loop is about half as fast as raw `socket.recv` + `MAVLink.parse_buffer`, and
byte-wise `parse_char` is ~7x slower still (reference §7.2-7.3, docs/mavlink-reference.md).

Dialect: `pymavlink.dialects.v20.ardupilotmega`. It is `common` plus the ArduPilot messages, so traffic from
ArduPilot tools (MAVProxy sends ArduPilot-only messages) decodes instead of being counted as unknown, and it is
the dialect MAVProxy itself loads; the parser and the common messages are the same code either way.
MAVLINK20=1 is set before pymavlink is imported (reference §6: otherwise pymavlink talks MAVLink 1).

Semantics
- udpin  binds HOST:PORT; `send` goes to every peer that has sent us at least one *valid* MAVLink packet
         (pymavlink's udpin replies to any sender; we do not let a sender of garbage become a peer). At most
         `max_peers` peers; a new sender takes the place of the least recently heard one only if that one has
         been silent for PEER_SILENT_S (a GCS sends HEARTBEAT at 1 Hz), else it is not made a peer (counted
         `peers_refused`; its packets are still read): senders from hundreds of source ports cannot push a live
         ground station out (they cut its ATTITUDE from 100/s to 4.75/s).
- udpout sends to HOST:PORT from an ephemeral port (bound to 127.0.0.1 when HOST is loopback, so nothing
         listens on other interfaces); replies are read on the same socket.
- tcp    client; connects at construction. A refused connection (nothing listens there: the peer's RST) fails at
         once, unless `wait_for_server_s` > 0 (a server that is still starting: retried that long); a connection
         attempt that gets no answer is retried until `connect_timeout_s`.
- tcpin  server; accepts up to `max_tcp_clients` clients (default 8; more are accepted and closed at once,
         counted `tcp_refused`), sends to all, one parser per client.
(TCP connect, accept and send queues: quadlink/link/tcp.py, the TcpTransport mixin; packing, writes and
batching: quadlink/link/sendpath.py, the SendPath mixin.)
- TCP writes never block: each connection has a send queue of at most `max_tx_queue_bytes` (default 256 KiB),
  flushed from `poll` and `send` (accepted clients also get a fixed 64 KiB kernel send buffer, so a client that
  stops reading is noticed within ~320 KiB rather than after Linux has autotuned ~4 MB); a tcpin client whose queue overflows (it does not read, or reads slower than
  we send) is dropped and counted (`tcp_slow_dropped`); on a `tcp` client link the packet that does not fit
  is dropped instead (`tx_queue_dropped`), so the one connection survives a stall of the other side.
- Each UDP datagram is parsed on its own: a packet cut short at the end of a datagram is counted as
  truncated and discarded, it never poisons the next datagram.
- No pymavlink exception escapes `poll`: bad prefixes, wrong lengths, CRC failures, bad signatures are
  counted in `stats` (robust parsing; anything else raised by the parser is caught and counted too).

Signing (reference §5): `setup_signing(key32, link_id, sign_outgoing, allow_unsigned, state=...)`. Pass one
`SigningState` to every link of a program: then they share one replay table and one clock-based timestamp
(PX4 and ArduPilot do the same; signing.py). Unlike pymavlink's own `check_signature`, the signature is
verified *before* the per-stream timestamp is advanced, so a forged or bit-flipped signature block (the CRC
does not cover it) cannot push the stream timestamp into the future and lock the real sender out. A packet
that carries a signature which does not verify (wrong key, replay, stale) is always refused, whatever
`allow_unsigned` says; only packets without a signature go to `allow_unsigned`. On a udpin link with signing
on, only correctly signed packets create or refresh a peer (unless `unsigned_peers=True`: a program that
accepts unsigned input anyway), so unsigned exempt messages (RADIO_STATUS) cannot push a keyed peer out.
"""
from __future__ import annotations

import errno
import os
import select
import socket
import time
from typing import Callable

os.environ["MAVLINK20"] = "1"
from quadlink.link.endpoint import Endpoint, LinkError, parse_endpoint  # noqa: E402
from quadlink.link.signing import KEY_LEN, SIGNING_EPOCH_UNIX_S, SIGNING_TICKS_PER_S, LinkSigning, SigningState  # noqa: E402
from quadlink.link.parser import MAX_DATAGRAM_BYTES, LinkStats, mavlink, new_parser, parse_datagram, parse_into  # noqa: E402,F401
from quadlink.link.tlog import TlogWriter  # noqa: E402
from quadlink.link.sendpath import BATCH_MAX_BYTES, SendPath  # noqa: E402,F401
from quadlink.link.tcp import MAX_TCP_CLIENTS, MAX_TX_QUEUE_BYTES, TCP_SNDBUF_BYTES, TcpTransport  # noqa: E402,F401

_MAX_DATAGRAMS_PER_POLL = 2048
_RECV_BUF = 65536
PEER_SILENT_S = 3.0          # udpin at max_peers: a peer silent this long gives its place to a new sender


class MavConnection(SendPath, TcpTransport):
    """A MAVLink 2 link: `send(msg)`, `poll(timeout_s) -> [msg]`, `fileno()`, `close()`.

    `mav` is the pymavlink MAVLink object used to pack (so `conn.mav.heartbeat_send(...)` works and goes
    through this link, signed if signing is on). `source_system`/`source_component` set its ids.
    `tlog`: a path or a shared TlogWriter (then not closed here); every packet sent and every valid packet
    received is logged (see tlog.py), stamped by `tlog_clock_us` (default wall clock). With `tlog_rx=False`
    received packets are not logged by `poll`; the owner logs each one when it handles it (`log_rx(msg)`), which
    keeps the log's interleaving independent of how datagrams happened to be batched (lockstep determinism).
    """

    def __init__(self, url: str | Endpoint, source_system: int = 1, source_component: int = 1, *,
                 tlog=None, tlog_clock_us: Callable[[], int] | None = None, max_peers: int = 16,
                 connect_timeout_s: float = 5.0, rcvbuf_bytes: int = 1 << 22, tlog_rx: bool = True,
                 max_tcp_clients: int = MAX_TCP_CLIENTS, max_tx_queue_bytes: int = MAX_TX_QUEUE_BYTES,
                 wait_for_server_s: float = 0.0):
        self.endpoint = url if isinstance(url, Endpoint) else parse_endpoint(url)
        self.stats = LinkStats()
        self.mav = new_parser(source_system, source_component, self)
        self.max_peers = max_peers
        self._peers: dict = {}               # addr -> last time heard (udpin)
        self._dest = None                    # udpout destination
        self._clients: dict = {}             # tcpin: socket -> parser
        self._txq: dict = {}                 # TCP: socket -> bytearray not yet accepted by the kernel
        self._addrs: dict = {}               # tcpin: socket -> client address (msg._addr)
        self.max_tcp_clients = int(max_tcp_clients)
        self.max_tx_queue_bytes = int(max_tx_queue_bytes)
        self._peers_need_sig = False         # udpin + signing: only signed packets make a peer
        self._sock: socket.socket | None = None
        self._listen: socket.socket | None = None
        self._rbuf = bytearray(_RECV_BUF)
        self._rview = memoryview(self._rbuf)
        self._own_tlog = bool(tlog) and not isinstance(tlog, TlogWriter)
        self._tlog = tlog if isinstance(tlog, TlogWriter) else (TlogWriter(tlog, tlog_clock_us) if tlog else None)
        self._tlog_rx = self._tlog if tlog_rx else None
        self._closed = False
        ep = self.endpoint
        self._dgram = ep.kind in ("udpin", "udpout")
        try:
            if ep.kind in ("udpin", "udpout"):
                self._open_udp(ep, rcvbuf_bytes)
            elif ep.kind == "tcpin":
                self._open_tcpin(ep)
            else:
                self._open_tcp(ep, connect_timeout_s, wait_for_server_s)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ setup
    def _open_udp(self, ep: Endpoint, rcvbuf_bytes: int) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock = s
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
        except OSError:
            pass
        if ep.kind == "udpin":
            self._bind(s, ep.host, ep.port)
        else:
            try:
                addr = socket.gethostbyname(ep.host)
            except OSError as e:
                raise LinkError(f"{ep}: cannot resolve host {ep.host!r} ({e})") from None
            self._dest = (addr, ep.port)
            self._bind(s, "127.0.0.1" if addr.startswith("127.") else "0.0.0.0", 0)
        s.setblocking(False)

    def _bind(self, s: socket.socket, host: str, port: int) -> None:
        try:
            s.bind((host, port))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise LinkError(f"{self.endpoint}: port {port} is already in use on {host}") from None
            if e.errno == errno.EADDRNOTAVAIL:
                raise LinkError(f"{self.endpoint}: {host} is not an address of this machine") from None
            raise LinkError(f"{self.endpoint}: cannot bind {host}:{port} ({e.strerror})") from None

    # ------------------------------------------------------------------ ids
    @property
    def source_system(self) -> int:
        return self.mav.srcSystem

    @source_system.setter
    def source_system(self, v: int) -> None:
        self.mav.srcSystem = int(v)

    @property
    def source_component(self) -> int:
        return self.mav.srcComponent

    @source_component.setter
    def source_component(self, v: int) -> None:
        self.mav.srcComponent = int(v)

    # aliases in pymavlink spelling
    srcSystem = source_system
    srcComponent = source_component

    @property
    def local_address(self) -> tuple:
        s = self._listen or self._sock
        return s.getsockname()

    @property
    def peers(self) -> list:
        """Addresses `send` goes to."""
        if self.endpoint.kind == "udpin":
            return list(self._peers)
        if self.endpoint.kind == "udpout":
            return [self._dest]
        return [c.getpeername() for c in self._clients]

    # ------------------------------------------------------------------ signing
    def setup_signing(self, key: bytes, link_id: int = 0, sign_outgoing: bool = True,
                      allow_unsigned: Callable[[int], bool] | None = None,
                      initial_timestamp: int | None = None, *, state: SigningState | None = None,
                      unsigned_peers: bool = False) -> None:
        """Enable MAVLink 2 signing (reference §5). key: 32 bytes. allow_unsigned(msg_id) -> bool decides
        whether a packet *without* a signature is still accepted (None: none is); a packet whose signature does
        not verify is always refused. `state`: the program's SigningState shared by all its links (one replay
        table, one timestamp); default a new one for this link. `initial_timestamp` (tests, tools): sign with
        this timestamp and +1 per packet instead of the clock."""
        if not isinstance(key, (bytes, bytearray)) or len(key) != KEY_LEN:
            raise LinkError(f"signing key must be {KEY_LEN} bytes")
        if not 0 <= int(link_id) <= 255:
            raise LinkError(f"signing link_id must be in 0..255, got {link_id!r}")
        if state is None:
            if initial_timestamp is None:
                state = SigningState(bytes(key))
            else:
                t0 = SIGNING_EPOCH_UNIX_S + int(initial_timestamp) / SIGNING_TICKS_PER_S
                state = SigningState(bytes(key), clock=lambda: t0)
        elif bytes(key) != state.secret_key:
            raise LinkError("signing key differs from the shared signing state's key")
        self.signing_state = state

        def accept(mav, msg_id, _allow=allow_unsigned):
            bad = getattr(mav, "sig_failed", False)      # set by SafeMAVLink.check_signature for this packet
            mav.sig_failed = False
            return not bad and _allow is not None and bool(_allow(msg_id))

        sg = LinkSigning(state, link_id, sign_outgoing, accept)
        self.mav.signing = sg
        for parser in self._clients.values():
            parser.signing = sg
        self._peers_need_sig = not unsigned_peers

    def disable_signing(self) -> None:
        self.mav.signing = mavlink.MAVLinkSigning()
        for parser in self._clients.values():
            parser.signing = self.mav.signing
        self._peers_need_sig = False
        self.signing_state = None

    @property
    def signing_enabled(self) -> bool:
        return self.mav.signing.secret_key is not None

    signing_state: SigningState | None = None

    # ------------------------------------------------------------------ receive
    @property
    def is_udp(self) -> bool:
        """A datagram link (udpin / udpout): poll() reads until the socket is empty or the chunk is full."""
        return self._dgram

    def fileno(self) -> int:
        s = self._listen if self._listen is not None else self._sock
        return s.fileno() if s is not None else -1

    def wait_sockets(self) -> list:
        """Every socket input can arrive on, for select(): the UDP socket, or a TCP server's listening
        socket plus its accepted clients (fileno() alone would miss client data on a tcpin link)."""
        if self._closed:
            return []
        socks = [s for s in (self._listen, self._sock) if s is not None]
        socks.extend(self._clients)
        return socks

    def poll(self, timeout_s: float = 0.0, max_datagrams: int = _MAX_DATAGRAMS_PER_POLL) -> list:
        """Wait up to timeout_s for input, then return the valid messages of at most `max_datagrams` datagrams
        (UDP; the rest stay queued in the socket for the next call), maybe []."""
        if self._closed:
            return []
        if self.signing_state is not None and self.signing_state.timestamp_file:
            self.signing_state.maybe_save(time.monotonic())
        if self._dgram:                              # udpin / udpout
            if timeout_s > 0.0:
                r, _, _ = select.select((self._sock,), (), (), timeout_s)
                if not r:
                    return []
            return self._poll_udp(max_datagrams)
        return self._poll_tcp(timeout_s)

    def _poll_udp(self, max_datagrams: int) -> list:
        out: list = []
        recv = self._sock.recvfrom_into
        rbuf = self._rbuf
        st = self.stats
        mav = self.mav
        peers = self._peers
        tlog, skip, light = self._tlog_rx, self.skip_decode, self.light_decode
        for _ in range(max_datagrams):
            try:
                n, addr = recv(rbuf)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                st.tx_errors += 1     # e.g. ICMP port unreachable reported on a later recv
                continue
            st.rx_datagrams += 1
            if n > MAX_DATAGRAM_BYTES:
                st.rx_oversize += 1
                st.rx_bad += 1
                continue
            k = len(out)
            if parse_datagram(mav, rbuf[:n], out, st, tlog, addr, skip, light) and (
                    not self._peers_need_sig or any(m._signed for m in out[k:])):
                now = time.monotonic()
                if addr not in peers and len(peers) >= self.max_peers:
                    oldest = min(peers, key=peers.get)
                    if now - peers[oldest] < PEER_SILENT_S:
                        st.peers_refused += 1             # every peer is live: the newcomer waits (docstring)
                        continue
                    del peers[oldest]
                peers[addr] = now
        return out

    # message ids the owner never reads (e.g. quadlink.offboard.telemetry.UNREAD_STREAMS): on unsigned UDP links
    # their valid frames are counted and logged but not decoded (quadlink.link.parser.parse_datagram)
    skip_decode: frozenset = frozenset()
    # {message id: decode} of quadlink.link.light: on unsigned UDP links those frames become light messages
    # (fields, ids, buffer; not pymavlink objects), for an owner that reads only their fields (the flight)
    light_decode: dict | None = None

    def _parse(self, parser, data, out: list, addr, datagram: bool) -> bool:
        if datagram:
            return parse_datagram(parser, data, out, self.stats, self._tlog_rx, addr, self.skip_decode,
                                  self.light_decode)
        return parse_into(parser, data, out, self.stats, self._tlog_rx, addr, datagram)

    def log_rx(self, msg) -> None:
        """Log a received message now (for `tlog_rx=False`)."""
        if self._tlog is not None:
            self._tlog.write(msg.get_msgbuf())

    def wait_message(self, types, timeout_s: float, condition: Callable | None = None):
        """Poll until a message whose type is in `types` (str or set) arrives; others are discarded.
        Returns the message or None on timeout. A convenience for scripts and tests, not the hot path."""
        if isinstance(types, str):
            types = {types}
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            for m in self.poll(min(left, 0.05)):
                if m.get_type() in types and (condition is None or condition(m)):
                    return m

    # ------------------------------------------------------------------ close
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.signing_state is not None:
            self.signing_state.save()            # persisted at shutdown (no-op without a timestamp file)
        for c in list(self._clients):
            self._drop_client(c)
        for s in (self._sock, self._listen):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        if self._tlog is not None and self._own_tlog:
            self._tlog.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
