"""The send path of MavConnection (a mixin): packing (precompiled codecs for the hot unsigned messages,
pymavlink otherwise), the per-peer write, and begin_batch/end_batch (several whole packets in one UDP datagram,
as ArduPilot sends on packet boundaries). Semantics of the whole link: the docstring of connection.py.

Never raises on a network error: failures are counted in `stats` (tx_errors).
"""
from __future__ import annotations

import socket
from typing import TYPE_CHECKING, Any

from quadlink.link.codecs import CODEC_BY_CLASS, pack_payloads
from quadlink.link.endpoint import Endpoint
from quadlink.link.parser import LinkStats
from quadlink.link.tlog import TlogWriter

BATCH_MAX_BYTES = 1400              # begin_batch(): one datagram stays within an Ethernet MTU


class SendPath:
    """The sending half of MavConnection; it owns the attributes below, set in MavConnection.__init__."""

    stats: LinkStats
    mav: Any                         # the pymavlink MAVLink packer of the link
    endpoint: Endpoint
    _sock: socket.socket | None
    _dest: Any                       # udpout destination address
    _peers: dict                     # udpin: addr -> last time heard
    _clients: dict                   # tcpin: socket -> parser
    _tlog: TlogWriter | None
    _dgram: bool                     # udpin / udpout
    _closed: bool

    if TYPE_CHECKING:               # defined by TcpTransport
        def _tcp_send(self, c: socket.socket, buf) -> None: ...
    # ------------------------------------------------------------------ send
    def send(self, msg) -> None:
        """Pack msg (seq, ids, signature) and send it to the peer(s). Never raises on a network error.
        Unsigned hot messages are packed by their precompiled codec (quadlink.link.codecs: the same bytes)."""
        mav = self.mav
        c = CODEC_BY_CLASS.get(type(msg))
        if c is None or mav.signing.sign_outgoing or mav.send_callback is not None:
            mav.send(msg)
            return
        buf = c.pack(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        msg._msgbuf = buf
        self.write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)

    def send_args(self, cls, args) -> None:
        """send(cls(*args)) without building the message object when cls has a codec and the link is unsigned
        (the per-step telemetry: quadlink.link.codecs.Codec.pack_args, the same bytes); else through send()."""
        mav = self.mav
        c = CODEC_BY_CLASS.get(cls)
        if c is None or mav.signing.sign_outgoing or mav.send_callback is not None:
            self.send(cls(*args))
            return
        buf = c.pack_args(args, mav.seq, mav.srcSystem, mav.srcComponent)
        b = self._batch
        if (b is not None and self._tlog is None and self._dgram and not self._closed
                and len(b) + len(buf) <= BATCH_MAX_BYTES):
            b += buf                              # write()'s batch path, for the per-step frame (unchanged)
            self._batch_n += 1
        else:
            self.write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)

    def packs_payloads(self) -> bool:
        """True if send_payloads may be used: an unsigned link without a send callback (as send_args' codec path)."""
        mav = self.mav
        return not mav.signing.sign_outgoing and mav.send_callback is None

    def send_payloads(self, items) -> None:
        """send_args for several messages whose payloads are already packed ((codec, payload) pairs, see
        quadlink.link.codecs.pack_payloads): the same packets, sequence numbers, batching, .tlog and counters as
        one send_args per message, in one call. Only where packs_payloads() is True."""
        mav = self.mav
        bufs = pack_payloads(items, mav.seq, mav.srcSystem, mav.srcComponent)
        fast = self._tlog is None and self._dgram and not self._closed
        nbytes = 0
        for buf in bufs:
            b = self._batch
            if fast and b is not None and len(b) + len(buf) <= BATCH_MAX_BYTES:
                b += buf
                self._batch_n += 1
            else:
                self.write(buf)
            nbytes += len(buf)
        mav.seq = (mav.seq + len(bufs)) % 256
        mav.total_packets_sent += len(bufs)
        mav.total_bytes_sent += nbytes

    def write(self, buf) -> None:
        """File-like sink used by `mav.send`: sends one packed packet. Counts failures instead of raising."""
        if self._closed:
            return
        if self._tlog is not None:
            self._tlog.write(buf)
        kind = self.endpoint.kind
        st = self.stats
        if self._batch is not None and kind != "tcpin" and kind != "tcp":
            # begin_batch(): whole packets collected into one datagram (ArduPilot's packetised UDP)
            if len(self._batch) + len(buf) > BATCH_MAX_BYTES:
                self._send_batch()
            self._batch += buf
            self._batch_n += 1
            return
        if kind == "udpout":
            targets = (self._dest,)
        elif kind == "udpin":
            targets = self._peers
        else:
            for c in list(self._clients):
                self._tcp_send(c, buf)
            return
        sendto = self._sock.sendto
        for addr in targets:
            try:
                sendto(buf, addr)
                st.tx_packets += 1
            except OSError:
                st.tx_errors += 1

    _batch: bytearray | None = None
    _batch_n = 0

    def begin_batch(self) -> None:
        """Collect the packets sent until end_batch() into one UDP datagram (several whole MAVLink packets, at
        most BATCH_MAX_BYTES; a longer batch goes out in several), as ArduPilot sends UDP on packet boundaries:
        one sendto and one wake-up of the receiver per lockstep frame instead of one per message. TCP links
        are a byte stream and send as before."""
        if self._batch is None:
            self._batch = bytearray()
            self._batch_n = 0

    def end_batch(self) -> None:
        """Send what begin_batch() collected."""
        if self._batch is not None:
            self._send_batch()
            self._batch = None

    def _send_batch(self) -> None:
        buf, n = self._batch, self._batch_n
        if not buf or self._closed:
            self._batch_n = 0
            return
        self._batch = bytearray()
        self._batch_n = 0
        st = self.stats
        targets = (self._dest,) if self.endpoint.kind == "udpout" else self._peers
        sendto = self._sock.sendto
        for addr in targets:
            try:
                sendto(buf, addr)
                st.tx_packets += n
            except OSError:
                st.tx_errors += n
