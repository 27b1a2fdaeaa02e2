"""Light received messages: the lockstep frame's telemetry decoded into small slotted objects.

quadlink's flight reads six numbers and a time stamp of each ATTITUDE and LOCAL_POSITION_NED it receives, and
four rotor speeds of ACTUATOR_OUTPUT_STATUS: one frame per lockstep step. A pymavlink message (or the
precompiled codec's copy of one, quadlink.link.codecs) carries a header object, a payload copy and a ~20-entry
attribute dict; the objects here carry the fields, a header with the ids, the frame (`_msgbuf`, for the .tlog)
and the sender's address, and are built in one generated function: 0.8 against 1.8 us per ATTITUDE (thread
CPU, hot loop). Only a link whose owner opts in gets them (MavConnection.light_decode, set by the flight for
these three ids, and by sim_vehicle for the three setpoint messages it is answered with); every other receiver
gets pymavlink messages as before.

Field values are those of pymavlink's decode (same struct, same zero padding of a truncated payload; arrays
as lists); a frame that is not a valid unsigned MAVLink 2 frame of the message gives None, and the parser
falls back to the codec / pymavlink, which say why (tests/test_codecs.py checks both against pymavlink).
"""
from __future__ import annotations

from fastcrc.crc16 import mcrf4xx

from quadlink.link.parser import mavlink

LIGHT_MESSAGES = ("ATTITUDE", "LOCAL_POSITION_NED", "ACTUATOR_OUTPUT_STATUS")
# the vehicle's side: the setpoint of every lockstep step (sim_vehicle reads their fields, ids and buffer only)
SETPOINT_LIGHT_MESSAGES = ("SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET", "SET_POSITION_TARGET_LOCAL_NED")


class LightHeader:
    __slots__ = ("mlen", "seq", "srcSystem", "srcComponent", "msgId", "incompat_flags", "compat_flags")
    mlen: int
    seq: int
    srcSystem: int       # noqa: N815 (pymavlink's names)
    srcComponent: int    # noqa: N815
    msgId: int           # noqa: N815
    incompat_flags: int
    compat_flags: int


class LightMessage:
    """What a received message offers its reader: fields as attributes, `_header`, `_msgbuf`, `_addr`, and
    pymavlink's accessors for the type, ids and buffer."""
    __slots__ = ("_header", "_msgbuf", "_addr")
    _header: LightHeader
    _msgbuf: bytearray
    _addr: object
    _type = msgname = ""
    id = -1
    fieldnames: tuple = ()

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:          # noqa: N802 (pymavlink's names)
        return self._header.msgId

    def get_srcSystem(self) -> int:      # noqa: N802
        return self._header.srcSystem

    def get_srcComponent(self) -> int:   # noqa: N802
        return self._header.srcComponent

    def get_seq(self) -> int:
        return self._header.seq

    def get_header(self):
        return self._header

    def get_msgbuf(self):
        return self._msgbuf

    def to_dict(self) -> dict:
        d = {"mavpackettype": self._type}
        d.update((f, getattr(self, f)) for f in self.fieldnames)
        return d

    def __repr__(self) -> str:
        return f"{self._type} {self.to_dict()}"


def _decoder(cls):
    """(light class, decode(frame: bytearray) -> light message or None) for pymavlink message class cls."""
    names = list(cls.ordered_fieldnames)
    light = type("Light_" + cls.msgname, (LightMessage,), {
        "__slots__": tuple(names), "_type": cls.msgname, "msgname": cls.msgname, "id": cls.id,
        "fieldnames": tuple(cls.fieldnames)})
    sets, pos = [], 0
    for k, name in enumerate(names):
        n = cls.lengths[k]
        if cls.fieldtypes[cls.fieldnames.index(name)] == "char":
            raise ValueError(f"{cls.msgname}: string field {name} has no light decoder")
        sets.append(f"    m.{name} = t[{pos}]" if n == 1 else f"    m.{name} = list(t[{pos}:{pos + n}])")
        pos += n
    size = cls.unpacker.size
    ns = {"S": cls.unpacker, "new": object.__new__, "L": light, "LH": LightHeader, "crc16": mcrf4xx,
          "V2": mavlink.PROTOCOL_MARKER_V2, "X": bytes((cls.crc_extra,)), "Z": bytes(size), "SIZE": size,
          "MID": cls.id}
    src = ("def decode(frame):\n"
           "    mlen = frame[1]\n"
           "    if frame[0] != V2 or frame[2] != 0 or mlen != len(frame) - 12:\n"
           "        return None\n"
           "    if crc16(X, crc16(frame[1:-2])) != frame[-2] | (frame[-1] << 8):\n"
           "        return None\n"
           "    t = S.unpack_from(frame, 10) if mlen >= SIZE else S.unpack(frame[10:-2] + Z[mlen:])\n"
           "    h = new(LH)\n"
           "    h.mlen, h.seq, h.srcSystem, h.srcComponent = mlen, frame[4], frame[5], frame[6]\n"
           "    h.msgId, h.incompat_flags, h.compat_flags = MID, 0, frame[3]\n"
           "    m = new(L)\n"
           "    m._header, m._msgbuf = h, frame\n"
           + "\n".join(sets) + "\n    return m\n")
    exec(src, ns)                        # noqa: S102 (our own text, from the dialect's class)
    return light, ns["decode"]


def _table(names) -> dict:
    out = {}
    for name in names:
        cls = getattr(mavlink, "MAVLink_" + name.lower() + "_message")
        out[cls.id] = _decoder(cls)[1]
    return out


LIGHT_DECODE = _table(LIGHT_MESSAGES)      # msg id -> decode(frame): MavConnection.light_decode of the flight
SETPOINT_LIGHT_DECODE = _table(SETPOINT_LIGHT_MESSAGES)      # ... of the bundled vehicle's links
