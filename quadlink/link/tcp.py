"""TCP transport of MavConnection (a mixin): the `tcp` client's connect, the `tcpin` server's accept and its
clients, and non-blocking writes with a bounded send queue per connection.

Semantics (the module docstring of connection.py has the whole link's):
- tcp    client; connects at construction. A refused connection (nothing listens there: the peer's RST) fails at
         once, unless `wait_for_server_s` > 0 (a server that is still starting: retried that long); a connection
         attempt that gets no answer is retried until `connect_timeout_s`.
- tcpin  server; accepts up to `max_tcp_clients` clients (default 8; more are accepted and closed at once,
         counted `tcp_refused`), sends to all, one parser per client. At the cap, a client that has sent no valid
         MAVLink message for TCP_SILENT_S (every GCS sends HEARTBEAT at 1 Hz) gives its slot to the newcomer
         (dropped, counted `tcp_silent_dropped`): eight silent connections no longer lock a ground station out.
- Writes never block: each connection has a send queue of at most `max_tx_queue_bytes` (default 256 KiB),
  flushed from `poll` and `send`; accepted clients get a fixed 64 KiB kernel send buffer. A tcpin client whose
  queue overflows is dropped and counted (`tcp_slow_dropped`); on a `tcp` client link the packet that does not
  fit is dropped instead (`tx_queue_dropped`).
"""
from __future__ import annotations

import errno
import select
import socket
import time
from typing import TYPE_CHECKING, Any

from quadlink.link.endpoint import Endpoint, LinkUnreachable
from quadlink.link.parser import LinkStats, new_parser

MAX_TCP_CLIENTS = 8                  # tcpin default cap (sim-vehicle --max-tcp-clients)
MAX_TX_QUEUE_BYTES = 256 * 1024      # per TCP connection: seconds of the bundled vehicle's default telemetry
TCP_SNDBUF_BYTES = 64 * 1024         # kernel send buffer of an accepted client (fixed: no autotuning to 4 MB)
TCP_SILENT_S = 3.0                   # tcpin at the cap: a client silent this long gives its slot to a newcomer


class TcpTransport:
    """The TCP half of MavConnection; it owns the attributes below, set in MavConnection.__init__."""

    stats: LinkStats
    mav: Any                         # the pymavlink MAVLink packer of the link
    _clients: dict                   # socket -> parser (tcp: the one connection -> self.mav)
    _txq: dict                       # socket -> bytearray not yet accepted by the kernel
    _addrs: dict                     # tcpin: socket -> client address (msg._addr)
    _sock: socket.socket | None
    _listen: socket.socket | None
    max_tcp_clients: int
    max_tx_queue_bytes: int
    endpoint: Endpoint
    _rbuf: bytearray                 # the receive buffer and its memoryview, shared with the UDP path
    _rview: memoryview

    if TYPE_CHECKING:               # defined by MavConnection
        def _bind(self, s: socket.socket, host: str, port: int) -> None: ...

        def _parse(self, parser, data, out: list, addr, datagram: bool) -> bool: ...

    def _open_tcpin(self, ep: Endpoint) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen = s
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._bind(s, ep.host, ep.port)
        s.listen(8)
        s.setblocking(False)
        self._heard: dict = {}               # tcpin: socket -> monotonic time of its last valid message (or accept)

    def _open_tcp(self, ep: Endpoint, timeout_s: float, wait_for_server_s: float = 0.0) -> None:
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        while True:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.settimeout(max(0.1, deadline - time.monotonic()))
            try:
                s.connect((ep.host, ep.port))
                break
            except OSError as e:
                s.close()
                now = time.monotonic()
                if e.errno == errno.ECONNREFUSED and now - t0 >= wait_for_server_s:
                    # the peer answered "nothing listens here": waiting out connect_timeout_s changes nothing
                    raise LinkUnreachable(f"{ep}: cannot connect (connection refused: nothing listens on "
                                          f"{ep.host}:{ep.port})") from None
                if now >= deadline and now - t0 >= wait_for_server_s:
                    raise LinkUnreachable(f"{ep}: cannot connect ({e.strerror or e})") from None
                time.sleep(0.1)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.setblocking(False)   # sends are queued (_tcp_send/_flush), receives gated by select
        self._sock = s
        self._clients[s] = self.mav

    def _tcp_send(self, c, buf) -> None:
        """Send one packet on a TCP connection without blocking, or queue it (see the module docstring)."""
        st = self.stats
        q = self._txq.get(c)
        if q:                                       # keep packet order: behind what is already waiting
            if len(q) + len(buf) > self.max_tx_queue_bytes:
                self._overflow(c)
                return
            q += buf
            st.tx_packets += 1
            self._flush(c)
            return
        try:
            n = c.send(buf)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            st.tx_errors += 1
            self._drop_client(c)
            return
        st.tx_packets += 1
        if n < len(buf):
            self._txq[c] = bytearray(buf[n:])

    def _overflow(self, c) -> None:
        if self.endpoint.kind == "tcpin":
            self.stats.tcp_slow_dropped += 1
            self._drop_client(c)
        else:
            self.stats.tx_queue_dropped += 1

    def _flush(self, c) -> None:
        q = self._txq.get(c)
        if not q:
            return
        try:
            n = c.send(q)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self.stats.tx_errors += 1
            self._drop_client(c)
            return
        del q[:n]
        if not q:
            del self._txq[c]

    @property
    def tx_queued_bytes(self) -> int:
        """Bytes waiting in the TCP send queues."""
        return sum(len(q) for q in self._txq.values())

    def _poll_tcp(self, timeout_s: float) -> list:
        out: list = []
        for c in list(self._txq):
            self._flush(c)
        socks = list(self._clients)
        if self._listen is not None:
            socks.append(self._listen)
        if not socks:
            if timeout_s > 0:
                time.sleep(timeout_s)
            return out
        r, _, _ = select.select(socks, (), (), max(0.0, timeout_s))
        for s in r:
            if s is self._listen:
                self._accept()
                continue
            try:
                n = s.recv_into(self._rbuf)
            except (TimeoutError, BlockingIOError, InterruptedError):
                continue
            except OSError:
                n = 0
            if n == 0:
                self._drop_client(s)
                continue
            self.stats.rx_datagrams += 1
            k = len(out)
            self._parse(self._clients[s], self._rview[:n], out, self._addrs.get(s), datagram=False)
            if len(out) > k and self._listen is not None:
                self._heard[s] = time.monotonic()
        return out

    def _accept(self) -> None:
        try:
            c, _addr = self._listen.accept()
        except OSError:
            return
        now = time.monotonic()
        if len(self._clients) >= self.max_tcp_clients:
            silent = min(self._clients, key=lambda k: self._heard.get(k, now), default=None)
            if silent is not None and now - self._heard.get(silent, now) >= TCP_SILENT_S:
                self.stats.tcp_silent_dropped += 1    # its slot goes to the newcomer (module docstring)
                self._drop_client(silent)
        if len(self._clients) >= self.max_tcp_clients:
            self.stats.tcp_refused += 1               # over the cap: closed at once (documented default)
            try:
                c.close()
            except OSError:
                pass
            return
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            c.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, TCP_SNDBUF_BYTES)
        except OSError:
            pass
        c.setblocking(False)
        parser = new_parser(self.mav.srcSystem, self.mav.srcComponent, None)
        parser.signing = self.mav.signing
        self._clients[c] = parser
        self._addrs[c] = _addr
        self._heard[c] = now

    def _drop_client(self, c) -> None:
        self._clients.pop(c, None)
        self._txq.pop(c, None)
        self._addrs.pop(c, None)
        if self._listen is not None:
            self._heard.pop(c, None)
        try:
            c.close()
        except OSError:
            pass
        if c is self._sock:
            self._sock = None
