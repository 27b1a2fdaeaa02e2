"""Precompiled MAVLink 2 codecs for the few messages of every lockstep step (the hot path).

pymavlink packs and decodes each message through generic Python code (a header object, a payload copy, the
field reordering loop, a message object built field by field): ~10 us to pack and ~15 us to decode one
ATTITUDE on a loaded 2-core VM, against ~2 us for one `struct.Struct` pack plus the C CRC. Per lockstep step
the vehicle packs its frame (ATTITUDE, ACTUATOR_OUTPUT_STATUS, LOCAL_POSITION_NED) and decodes one setpoint,
quadlink the reverse, so these dominate the link's CPU (docs/flying-real-vehicles.md, loop timing).

A codec is generated from the pymavlink message class itself (its wire-order field names, array lengths,
struct format, message id and CRC extra), so it cannot drift from the dialect: `pack` produces byte-identical
frames (MAVLink 2, trailing zero bytes of the payload stripped, CRC-16/MCRF4XX with the CRC extra) and `decode`
returns the same message object with the same fields, header, CRC, `_msgbuf` and `_payload` as
`MAVLink.decode` (tests/test_codecs.py checks both on every field and on random values).

Only unsigned traffic takes the fast path: with signing on (outgoing signatures, or a secret key on the
receive side) the callers use pymavlink, whose signature handling (quadlink.link.parser.SafeMAVLink) is the
one that is reviewed.
"""
from __future__ import annotations

import inspect
import struct
from collections.abc import Callable, Sequence

from fastcrc.crc16 import mcrf4xx

from quadlink.link.parser import mavlink

# the messages of a lockstep step (sim_vehicle/lockstep.py FRAME; the setpoints of quadlink.outputs) and the
# numeric streams PX4 sends beside them on its onboard link (quadlink/autopilots/px4.py ONBOARD_HZ, 5..100 Hz)
HOT_MESSAGES = ("ATTITUDE", "LOCAL_POSITION_NED", "ACTUATOR_OUTPUT_STATUS", "ATTITUDE_QUATERNION", "ODOMETRY",
                "HIGHRES_IMU", "GLOBAL_POSITION_INT", "ATTITUDE_TARGET", "VFR_HUD", "SERVO_OUTPUT_RAW",
                "SYS_STATUS", "EXTENDED_SYS_STATE", "GPS_RAW_INT", "TIMESYNC", "HEARTBEAT",
                "SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET", "SET_POSITION_TARGET_LOCAL_NED")

_HEADER9 = struct.Struct("<BBBBBBHB")    # a MAVLink 2 header after the magic byte
_MAGIC = bytes((mavlink.PROTOCOL_MARKER_V2,))
_CRC = struct.Struct("<H")
_V2 = mavlink.PROTOCOL_MARKER_V2
_Header = mavlink.MAVLink_header
_new = object.__new__
# what MAVLink.decode sets on a decoded message (beside its fields); _payload from byte 6, as pymavlink does
_DECODED = {"_header": "h", "_payload": "frame[6:-2]", "_msgbuf": "frame", "_crc": "crc", "_signed": "False",
            "_link_id": "None"}


class Codec:
    """pack(msg, seq, src_system, src_component) -> bytes; decode(frame: bytearray) -> message or None
    (None: not a valid frame of this message; the caller falls back to pymavlink, which says why)."""

    def __init__(self, cls):
        self.cls = cls
        self.msg_id = cls.id
        self.crc_extra = cls.crc_extra
        self.size = cls.unpacker.size
        self._struct = cls.unpacker
        self._cextra = bytes((cls.crc_extra,))
        args, fields, by_arg = [], [], []
        for k, name in enumerate(cls.ordered_fieldnames):
            n = cls.lengths[k]
            a = cls.fieldnames.index(name)              # its place among the constructor's arguments
            ftype = cls.fieldtypes[a]
            if ftype == "char":
                raise ValueError(f"{cls.msgname}: string field {name} has no fast codec")
            if n > 1:
                args.extend(f"m.{name}[{i}]" for i in range(n))
                by_arg.extend(f"a[{a}][{i}]" for i in range(n))
            else:
                args.append(f"m.{name}")
                by_arg.append(f"a[{a}]")
            fields.append((name, n))
        # the constructor arguments in field order, from the wire-order tuple t
        starts, pos = {}, 0
        for name, n in fields:
            starts[name] = (pos, n)
            pos += n
        # the decoded message's attributes, in the order its __init__ sets them (MAVLink_message.__init__, then
        # the class's own), filled in one dict display instead of ~20 attribute stores and a header __init__
        proto = cls(*[[0] * cls.lengths[cls.ordered_fieldnames.index(f)] if cls.lengths[
            cls.ordered_fieldnames.index(f)] > 1 else 0 for f in cls.fieldnames])
        items = []
        for key in proto.__dict__:
            if key in starts:
                s, n = starts[key]
                items.append(f"{key!r}: " + (f"t[{s}]" if n == 1 else f"list(t[{s}:{s + n}])"))
            elif key in _DECODED:
                items.append(f"{key!r}: {_DECODED[key]}")
            else:
                items.append(f"{key!r}: K_{key}")
        # the constructor's defaults (MAVLink 2 extension fields), for argument lists that stop before them
        params = list(inspect.signature(cls.__init__).parameters.values())[1:]
        self._nargs = len(params)
        self._defaults = tuple(p.default for p in params)
        ns = {"S": self._struct, "new": object.__new__, "C": cls, "H": _Header, "H9": _HEADER9.pack,
              "CRCP": _CRC.pack, "crc": mcrf4xx, "CX": self._cextra, "MAGIC": _MAGIC, "N": self._nargs,
              "D": self._defaults, "MLO": self.msg_id & 0xFFFF, "MHI": self.msg_id >> 16}
        ns.update({f"K_{k}": v for k, v in proto.__dict__.items() if k not in starts and k not in _DECODED})
        # the frame of payload p: MAVLink 2 cuts trailing zero bytes (at least one stays); the CRC runs over the
        # header without the magic byte, the payload and the CRC extra
        frame = ("    q = p.rstrip(b'\\x00') or p[:1]\n"
                 "    hq = H9(len(q), 0, 0, seq, src_system, src_component, MLO, MHI) + q\n"
                 "    return MAGIC + hq + CRCP(crc(CX, crc(hq)))\n")
        exec(f"def payload(m):\n    return S.pack({', '.join(args)})\n"          # noqa: S102 (our own text)
             f"def payload_args(a):\n    return S.pack({', '.join(by_arg)})\n"
             f"def pack(m, seq, src_system, src_component):\n    p = S.pack({', '.join(args)})\n{frame}"
             f"def pack_args(a, seq, src_system, src_component):\n    if len(a) < N:\n"
             f"        a = (*a, *D[len(a):])\n    p = S.pack({', '.join(by_arg)})\n{frame}"
             f"def build(t, frame, crc, h):\n    m = new(C)\n    m.__dict__ = {{{', '.join(items)}}}\n"
             f"    return m\n", ns)
        self._payload = ns["payload"]
        self._payload_args = ns["payload_args"]
        # pack(msg, seq, src_system, src_component) -> the frame's bytes, one generated function (struct pack,
        # MAVLink 2 truncation, header, CRC); pack_args(args, ...): the frame of cls(*args) without building the
        # message object (args in the constructor's order, arrays as sequences of their full length; omitted
        # trailing ones take the constructor's defaults): the same bytes as pack(cls(*args), ...)
        self.pack: Callable[[object, int, int, int], bytes] = ns["pack"]
        self.pack_args: Callable[[Sequence, int, int, int], bytes] = ns["pack_args"]
        self._build = ns["build"]

    def decode(self, frame: bytearray):
        """An unsigned MAVLink 2 frame (whole, incompat_flags 0) of this message, as MAVLink.decode returns it."""
        mlen = frame[1]
        if frame[0] != _V2 or frame[2] != 0 or mlen != len(frame) - 12:
            return None
        crc = frame[-2] | (frame[-1] << 8)
        if mcrf4xx(self._cextra, mcrf4xx(frame[1:-2])) != crc:
            return None
        size = self.size
        if mlen >= size:
            t = self._struct.unpack_from(frame, 10)
        else:
            t = self._struct.unpack(frame[10:-2] + bytes(size - mlen))
        h = _new(_Header)
        h.__dict__ = {"mlen": mlen, "seq": frame[4], "srcSystem": frame[5], "srcComponent": frame[6],
                      "msgId": self.msg_id, "incompat_flags": 0, "compat_flags": frame[3]}
        return self._build(t, frame, crc, h)


def pack_payloads(items, seq: int, src_system: int, src_component: int) -> list:
    """Frame (codec, payload) pairs in one call (the vehicle's lockstep frame: sim_vehicle.telemetry.frame_payloads):
    the packets, numbered seq, seq + 1, ... (mod 256). A payload is the codec's struct packed with the message's
    fields in wire order, or that with some of its trailing zero bytes left off (MAVLink 2 cuts them anyway; at
    least one byte stays), so each packet is the same bytes as `codec.pack_args(args, ...)` of those fields
    (tests/test_codecs.py)."""
    out = []
    hpack, cpack = _HEADER9.pack, _CRC.pack
    for c, p in items:
        q = p.rstrip(b"\x00") or p[:1]
        mid = c.msg_id
        hq = hpack(len(q), 0, 0, seq, src_system, src_component, mid & 0xFFFF, mid >> 16) + q
        out.append(_MAGIC + hq + cpack(mcrf4xx(c._cextra, mcrf4xx(hq))))
        seq = (seq + 1) & 0xFF
    return out


def _table():
    by_class, by_id = {}, {}
    for name in HOT_MESSAGES:
        cls = getattr(mavlink, "MAVLink_" + name.lower() + "_message")
        c = Codec(cls)
        by_class[cls] = c
        by_id[cls.id] = c
    return by_class, by_id


CODEC_BY_CLASS, CODEC_BY_ID = _table()
