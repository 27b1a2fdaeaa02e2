"""Parameter client: PARAM_REQUEST_READ by name (and PARAM_SET) with retries, answered by PARAM_VALUE.

Facts (reference §4.2 "Parameters", §8.9): ids are <= 16 characters, NUL-padded; PARAM_SET is answered by a
PARAM_VALUE echo (no COMMAND_ACK); INT32 values travel as float32 bit patterns on PX4 ("bytewise") but as a
plain C cast on ArduPilot, so the decoding depends on the autopilot.

Parameters this controller reads: PX4 MPC_THR_HOVER (hover thrust, 0..1), COM_OF_LOSS_T (offboard-loss
timeout, s); ArduPilot GUID_OPTIONS (bit 3 = "SetAttitudeTarget interprets Thrust As Thrust"),
MOT_THST_HOVER (hover throttle, 0..1), GUID_TIMEOUT (s). See docs/flying-real-vehicles.md.
"""
from __future__ import annotations

import logging
import math

from quadlink.autopilots.base import decode_param as decode_value    # one decoding, shared with the profiles
from quadlink.link import mavlink

__all__ = ["ParamClient", "ParamRequest", "decode_value"]
_log = logging.getLogger("quadlink.offboard.params")


def _pid(name: str) -> str:
    if not 0 < len(name) <= 16:
        raise ValueError(f"parameter id {name!r} must be 1..16 characters")
    return name


class ParamRequest:
    __slots__ = ("name", "sent_at", "tries", "value", "param_type", "done", "timed_out", "deadline_s")

    def __init__(self, name):
        self.name = name
        self.sent_at = 0.0
        self.tries = 0
        self.value = None
        self.param_type = None
        self.done = False
        self.timed_out = False
        self.deadline_s = 0.0


class ParamClient:
    def __init__(self, conn, target_system: int, target_component: int = 1, *, bytewise: bool = True,
                 timeout_s: float = 0.5, retries: int = 3):
        self.conn = conn
        self.target_system, self.target_component = target_system, target_component
        self.bytewise, self.timeout_s, self.retries = bytewise, timeout_s, retries
        self.pending: dict = {}
        self.values: dict = {}
        self.refused = 0                     # PARAM_VALUEs refused (not finite)
        self._refused_logged = -math.inf

    def read(self, name: str, now: float) -> ParamRequest:
        r = ParamRequest(_pid(name))
        self.pending[name] = r
        self._transmit(r, now)
        return r

    def _transmit(self, r: ParamRequest, now: float) -> None:
        self.conn.send(self.conn.mav.param_request_read_encode(self.target_system, self.target_component,
                                                               r.name.encode("ascii"), -1))
        r.tries += 1
        r.sent_at = now
        r.deadline_s = now + self.timeout_s

    def handle(self, m, now: float) -> None:
        if m._header.msgId != mavlink.MAVLINK_MSG_ID_PARAM_VALUE:
            return
        if m._header.srcSystem != self.target_system or m._header.srcComponent != self.target_component:
            return
        name = m.param_id if isinstance(m.param_id, str) else bytes(m.param_id).decode("ascii", "replace")
        name = name.rstrip("\x00")
        value = decode_value(m.param_value, m.param_type, self.bytewise)
        if not math.isfinite(value):
            # no autopilot reports a NaN / inf parameter (ArduPilot refuses to set one): a spoofer with the vehicle's
            # ids or a broken vehicle. Before: GUID_OPTIONS NaN -> int(nan), MC_ROLL_P NaN -> a NaN inner-loop model,
            # each "internal error in phase configure". Not stored; the request retries, then times out (one line)
            self.refused += 1
            if now - self._refused_logged >= 1.0:
                self._refused_logged = now
                _log.warning("[fly] PARAM_VALUE %s = %r refused: not finite (%d in all)", name, value, self.refused)
            return
        self.values[name] = value
        r = self.pending.pop(name, None)
        if r is not None:
            r.value, r.param_type, r.done = value, m.param_type, True

    def service(self, now: float) -> None:
        for name, r in list(self.pending.items()):
            if now < r.deadline_s:
                continue
            if r.tries > self.retries:
                r.done, r.timed_out = True, True
                del self.pending[name]
                continue
            self._transmit(r, now)
