"""Receive side of quadlink.link: pymavlink's parser made safe for hostile datagrams, and the link counters.

- `SafeMAVLink`: pymavlink's MAVLink (robust parsing on) whose signature check verifies the SHA-256 signature
  *before* advancing the per-stream replay timestamp. pymavlink's own `check_signature` stores the timestamp
  first, so one forged or bit-flipped signature block (the CRC does not cover it) with a far-future timestamp
  would make every later genuine packet of that stream look like a replay.
- `parse_into`: parse one datagram / stream chunk, append valid messages, classify and count the rest. Nothing
  raised by the parser escapes.
MAVLINK20=1 is set before pymavlink is imported (reference §6: otherwise pymavlink talks MAVLink 1).
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, fields

os.environ.setdefault("MAVLINK20", "1")
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

# A UDP datagram longer than this is dropped unparsed (counted as rx_oversize). The longest MAVLink 2 frame is
# 280 bytes; senders that pack several frames per datagram stay far below this (PX4 fills ~MTU-sized buffers).
# Without the cap one 64 KiB datagram of junk costs ~10-25 ms of pure-Python parsing, so a few hundred per
# second stall a 250 Hz loop (measured with testkit.fuzz: docs/reliability.md).
MAX_DATAGRAM_BYTES = 8192


@dataclass
class LinkStats:
    rx_datagrams: int = 0
    rx_packets: int = 0          # valid messages: returned by poll, or counted in rx_not_decoded
    rx_bad: int = 0              # all rejected input below, summed
    rx_parse_errors: int = 0     # bad prefix / length / header / payload
    rx_crc_errors: int = 0
    rx_sig_rejected: int = 0     # unsigned or badly signed while signing is on
    rx_truncated: int = 0        # datagram ended inside a packet
    rx_unknown: int = 0          # valid header, message id not in the dialect
    rx_oversize: int = 0         # UDP datagram longer than MAX_DATAGRAM_BYTES, dropped unparsed
    rx_not_decoded: int = 0      # valid (CRC checked) but of a type the receiver does not read (skip_decode)
    tx_packets: int = 0
    tx_errors: int = 0           # send failed (no route, buffer full, peer gone)
    tx_queue_dropped: int = 0    # tcp client link: packets dropped because the send queue was full
    tcp_slow_dropped: int = 0    # tcpin: clients dropped because their send queue overflowed (slow readers)
    tcp_refused: int = 0         # tcpin: connections closed at once because max_tcp_clients were connected
    tcp_silent_dropped: int = 0  # tcpin: clients silent >= TCP_SILENT_S dropped at the cap for a newcomer
    peers_refused: int = 0       # udpin: senders not made a peer because max_peers live peers were heard

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class SafeMAVLink(mavlink.MAVLink):
    """pymavlink's MAVLink with the signature checked before the replay timestamp is updated."""

    sig_failed = False           # this packet's signature did not verify (read by the allow-unsigned callback)

    def check_signature(self, msgbuf, srcSystem, srcComponent):  # noqa: N803 (pymavlink's names)
        self.sig_failed = True
        sg = self.signing
        h = hashlib.sha256(sg.secret_key)
        h.update(msgbuf[:-6])
        if h.digest()[:6] != msgbuf[-6:]:
            return False
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        key = (msgbuf[-13], srcSystem, srcComponent)
        last = sg.stream_timestamps.get(key)
        if last is not None:
            if timestamp <= last:
                return False
        elif timestamp + 6_000_000 < sg.timestamp:     # new stream more than 1 min behind us
            return False
        sg.stream_timestamps[key] = timestamp
        if timestamp > sg.timestamp:                   # the newest valid timestamp seen (signing.SigningState)
            sg.timestamp = timestamp
        self.sig_failed = False
        return True


def new_parser(src_system: int, src_component: int, writer) -> SafeMAVLink:
    m = SafeMAVLink(writer, src_system, src_component)
    m.robust_parsing = True
    return m


def reset_parser(m) -> None:
    m.buf = bytearray()
    m.buf_index = 0
    m.expected_length = mavlink.HEADER_LEN_V1 + 2
    m.have_prefix_error = False


def parse_into(parser, data, out: list, st: LinkStats, tlog, addr, datagram: bool) -> bool:
    """Parse data, append valid messages to out, count the rest; True if any message was valid."""
    good = False
    try:
        msgs = parser.parse_buffer(data)
    except Exception:          # robust parsing should prevent this; never let one escape
        msgs = None
        st.rx_parse_errors += 1
        st.rx_bad += 1
        reset_parser(parser)
    if msgs:
        for m in msgs:
            mid = m._header.msgId
            if mid >= 0:
                good = True
                st.rx_packets += 1
                m._addr = addr
                if tlog is not None:
                    tlog.write(m._msgbuf)
                out.append(m)
                continue
            st.rx_bad += 1
            if mid == mavlink.MAVLINK_MSG_ID_UNKNOWN:
                st.rx_unknown += 1
                continue
            reason = m.reason
            if reason == "Invalid signature":
                st.rx_sig_rejected += 1
            elif reason.startswith("invalid MAVLink CRC"):
                st.rx_crc_errors += 1
            else:
                st.rx_parse_errors += 1
    if datagram and parser.buf_len() > 0:
        st.rx_truncated += 1
        st.rx_bad += 1
        reset_parser(parser)
    return good


_V1, _V2 = mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2
_HLEN_V1, _HLEN_V2, _SIG_LEN = mavlink.HEADER_LEN_V1, mavlink.HEADER_LEN_V2, mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_MSG_MAP = mavlink.mavlink_map


def _count_error(st: LinkStats, reason: str) -> None:
    st.rx_bad += 1
    if reason == "Invalid signature":
        st.rx_sig_rejected += 1
    elif reason.startswith("invalid MAVLink CRC"):
        st.rx_crc_errors += 1
    else:
        st.rx_parse_errors += 1


def parse_datagram(parser, data, out: list, st: LinkStats, tlog, addr, skip=frozenset(), light=None) -> bool:
    """Parse one UDP datagram (any number of whole packets). Same results and counters as `parse_into`, but
    framed here: junk is skipped with bytes.find (C speed) instead of pymavlink's byte-at-a-time resync loop,
    and each frame goes straight to `parser.decode` (CRC, signature, payload). A frame that fails is skipped
    whole, as pymavlink's robust parser does. True if any message was valid.
    skip: message ids the receiver never reads; an unsigned MAVLink 2 frame of one whose CRC is right is counted
    (rx_packets, rx_not_decoded) and logged but not decoded (no message object); any other goes the usual way.
    light: {message id: decode(frame)} (quadlink.link.light): unsigned MAVLink 2 frames of those ids become light
    messages; a frame their decoder refuses goes the usual way (codec, then pymavlink, which says why)."""
    buf = data if type(data) is bytearray else bytearray(data)   # read only; its slices are the frames' bytearrays
    n = len(buf)
    i = 0
    good = False
    find = buf.find
    fast = parser.signing.secret_key is None      # unsigned link: hot messages through their codecs
    codecs = _CODECS
    while i < n:
        j = i
        if buf[i] != _V2 and buf[i] != _V1:     # back-to-back frames need no search
            j2, j1 = find(b"\xfd", i), find(b"\xfe", i)
            j = j2 if j1 < 0 or (0 <= j2 < j1) else j1
            if j < 0:
                st.rx_bad += 1
                st.rx_parse_errors += 1          # junk without a start marker (pymavlink: "Bad prefix")
                break
            st.rx_bad += 1                        # junk before the marker
            st.rx_parse_errors += 1
        if buf[j] == _V2:
            if n - j < 3:
                i = -1
                break
            flags = buf[j + 2]
            total = _HLEN_V2 + buf[j + 1] + 2 + (_SIG_LEN if flags & _SIGNED else 0)
        else:
            if n - j < 2:
                i = -1
                break
            flags = 0
            total = _HLEN_V1 + buf[j + 1] + 2
        if j + total > n:
            i = -1
            break                                 # truncated: counted below
        i = j + total
        if flags:
            if flags & ~_SIGNED:
                _count_error(st, "invalid incompat_flags")
                continue
        elif fast and buf[j] == _V2:
            mid = buf[j + 7] | (buf[j + 8] << 8) | (buf[j + 9] << 16)
            if mid in skip:
                cx = _CRC_EXTRA.get(mid)
                if cx is not None and mcrf4xx(cx, mcrf4xx(buf[j + 1:i - 2])) == buf[i - 2] | (buf[i - 1] << 8):
                    good = True
                    st.rx_packets += 1
                    st.rx_not_decoded += 1
                    if tlog is not None:
                        tlog.write(buf[j:i])
                    continue
            if light is not None:
                d = light.get(mid)
                if d is not None:
                    m = d(buf[j:i])
                    if m is not None:
                        good = True
                        st.rx_packets += 1
                        m._addr = addr
                        if tlog is not None:
                            tlog.write(m._msgbuf)
                        out.append(m)
                        continue
            # the precompiled codec of a hot message (quadlink.link.codecs); None: let pymavlink say what is wrong
            c = codecs.get(mid)
            if c is not None:
                m = c.decode(buf[j:i])
                if m is not None:
                    good = True
                    st.rx_packets += 1
                    m._addr = addr
                    if tlog is not None:
                        tlog.write(m._msgbuf)
                    out.append(m)
                    continue
        try:
            m = parser.decode(buf[j:i])
        except mavlink.MAVError as e:
            _count_error(st, e.message)
            continue
        except Exception:                         # never let one escape
            _count_error(st, "decode error")
            continue
        if m._header.msgId < 0:                   # MAVLink_unknown: valid header, id not in the dialect
            st.rx_bad += 1
            st.rx_unknown += 1
            continue
        good = True
        st.rx_packets += 1
        m._addr = addr
        if tlog is not None:
            tlog.write(m._msgbuf)
        out.append(m)
    if i >= 0:
        return good
    st.rx_truncated += 1                          # the datagram ended inside a packet
    st.rx_bad += 1
    return good


# the hot messages' codecs (codecs.py builds them from this module's dialect, hence imported last)
from quadlink.link.codecs import CODEC_BY_ID as _CODECS  # noqa: E402
from fastcrc.crc16 import mcrf4xx  # noqa: E402

_CRC_EXTRA = {mid: bytes((cls.crc_extra,)) for mid, cls in _MSG_MAP.items()}
