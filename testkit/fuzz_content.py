"""The content pools of testkit.fuzz: well-formed MAVLink messages with invalid values (NaN setpoints, impossible
commands, odd parameters, poisoned telemetry) and valid but foreign or harmful ones, plus the packing helpers.
`ContentPools` is a mixin of `testkit.fuzz.Fuzzer`; it needs `rng`, `mav`, `ts`, `tc` and `content` on self."""
from __future__ import annotations

import math
import os
import random
from typing import Any

from quadlink.link import mavlink

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v10 import ardupilotmega as mavlink1  # noqa: E402,F401  (re-exported to testkit.fuzz)

NAN, INF = float("nan"), float("inf")
BAD_FLOATS = (NAN, INF, -INF, 1e30, -1e30)
ATT_IGNORE, THR_IGNORE, RATES_IGNORE = 128, 64, 7
POS_ONLY, VEL_ONLY, ACC_ONLY = 0x0DF8, 0x0DC7, 0x0C3F
FORCE_ARM = 21196.0
KNOWN_PARAMS = (b"COM_OF_LOSS_T", b"COM_OBL_RC_ACT", b"MPC_THR_HOVER", b"GUID_TIMEOUT", b"GUID_OPTIONS",
                b"DISARM_DELAY", b"COM_DISARM_PRFLT", b"COM_DISARM_LAND", b"MAV_SYS_ID", b"SYSID_THISMAV",
                b"MPC_XY_VEL_MAX", b"SIM_SPEEDUP")
_unused_cmds = None


def unused_command_ids() -> list:
    """MAV_CMD values that no dialect message defines (so no receiver can have a meaning for them)."""
    global _unused_cmds
    if _unused_cmds is None:
        used = set(mavlink.enums["MAV_CMD"]) | set(mavlink1.enums["MAV_CMD"])
        _unused_cmds = [c for c in range(1, 65536) if c not in used and not 31000 <= c <= 31014]
    return _unused_cmds

def _q_from_euler(roll, pitch, yaw):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]

class ContentPools:
    """Message pools and packing for Fuzzer (see testkit.fuzz for the categories)."""

    rng: random.Random
    mav: Any                     # pymavlink MAVLink instance used to encode
    ts: int                      # target system id
    tc: int                      # target component id
    content: tuple               # the role's safe-pool kinds

    # ------------------------------------------------------------------ packing
    def _pack(self, msg, src=None, mav=None) -> bytes:
        r = self.rng
        m = mav or self.mav
        m.srcSystem, m.srcComponent = src if src is not None else (r.randint(1, 255), r.randint(0, 255))
        m.seq = r.randrange(256)
        return msg.pack(m)

    def _other_sys(self) -> int:
        r = self.rng
        while True:
            s = r.randint(1, 254)
            if s != self.ts:
                return s

    def _other_comp(self) -> int:
        r = self.rng
        while True:
            c = r.randint(1, 254)
            if c not in (0, self.tc):
                return c

    def _foreign_target(self):
        """(target_system, target_component) that is not the target: another system, or another component."""
        if self.rng.random() < 0.6:
            return self._other_sys(), self.rng.choice((0, 1, self.tc, self._other_comp()))
        return self.ts, self._other_comp()

    def _bad(self):
        return self.rng.choice(BAD_FLOATS)

    # ------------------------------------------------------------------ content pools (message objects)
    def _bad_setpoint(self):
        r, m, ts, tc = self.rng, self.mav, self.ts, self.tc
        t = r.randrange(1 << 32)
        v = r.randrange(9)
        ident = [1.0, 0.0, 0.0, 0.0]
        if v == 0:      # quaternion with NaN/Inf
            q = list(ident)
            q[r.randrange(4)] = r.choice((NAN, INF, -INF))
            return m.set_attitude_target_encode(t, ts, tc, RATES_IGNORE, q, 0, 0, 0, 0.5)
        if v == 1:      # non-unit quaternion, clearly outside a 1e-3 tolerance
            s = r.choice((0.0, 0.5, 0.9, 1.1, 2.0, 100.0))
            return m.set_attitude_target_encode(t, ts, tc, RATES_IGNORE, [s, 0.0, 0.0, 0.0], 0, 0, 0, 0.5)
        if v == 2:      # thrust out of [0, 1]
            return m.set_attitude_target_encode(t, ts, tc, RATES_IGNORE, ident, 0, 0, 0,
                                                r.choice((NAN, INF, -INF, -0.5, 1.5, 1e9, -1e9)))
        if v == 3:      # body rates NaN with attitude ignored (rates used)
            rates = [0.0, 0.0, 0.0]
            rates[r.randrange(3)] = r.choice((NAN, INF, -INF))
            return m.set_attitude_target_encode(t, ts, tc, ATT_IGNORE, ident, *rates, 0.5)
        if v == 4:      # impossible masks, thrust NaN as well
            mask = r.choice((ATT_IGNORE | RATES_IGNORE, 0xFF, ATT_IGNORE | 1, ATT_IGNORE | 2 | 4, THR_IGNORE))
            return m.set_attitude_target_encode(t, ts, tc, mask, [NAN] * 4, NAN, NAN, NAN, NAN)
        if v == 5:      # position NaN/Inf/1e30
            p = [0.0, 0.0, -1.0]
            p[r.randrange(3)] = self._bad()
            return m.set_position_target_local_ned_encode(t, ts, tc, mavlink.MAV_FRAME_LOCAL_NED, POS_ONLY, *p,
                                                          0, 0, 0, 0, 0, 0, 0, 0)
        if v == 6:      # velocity / acceleration / yaw NaN
            vel = [0.0, 0.0, 0.0]
            vel[r.randrange(3)] = self._bad()
            mask = r.choice((VEL_ONLY, ACC_ONLY))
            yaw = r.choice((0.0, NAN, INF))
            if mask == VEL_ONLY:
                return m.set_position_target_local_ned_encode(t, ts, tc, 1, mask, 0, 0, 0, *vel, 0, 0, 0, yaw, 0)
            return m.set_position_target_local_ned_encode(t, ts, tc, 1, mask, 0, 0, 0, 0, 0, 0, *vel, yaw, 0)
        if v == 7:      # undefined frame numbers (position also NaN)
            frame = r.choice((200, 255, 99))
            return m.set_position_target_local_ned_encode(t, ts, tc, frame, POS_ONLY, NAN, NAN, NAN,
                                                          0, 0, 0, 0, 0, 0, 0, 0)
        # impossible/undefined masks with NaN everywhere
        mask = r.choice((0, 0x0200 | ACC_ONLY, 0xF000, 0xFFFF))
        return m.set_position_target_local_ned_encode(t, ts, tc, 1, mask, *([NAN] * 11))

    def _bad_command(self):
        r, m, ts, tc = self.rng, self.mav, self.ts, self.tc
        conf = r.randrange(256)
        v = r.randrange(6)
        if v == 0:      # ARM_DISARM: param1 neither 0 nor 1 (PX4 lroundf semantic: none of these round to 0/1)
            p1 = r.choice((NAN, INF, -INF, -1.0, 2.0, 1e30, -1e30, 7.0))
            p2 = r.choice((0.0, NAN, FORCE_ARM))
            return m.command_long_encode(ts, tc, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, conf, p1, p2, 0, 0, 0, 0, 0)
        if v == 1:      # DO_SET_MODE with NaN / undefined main mode
            p1 = r.choice((NAN, INF, 1.0))
            p2 = NAN if p1 != 1.0 else r.choice((NAN, INF, -INF, -1.0, 1e30, 255.0))
            return m.command_long_encode(ts, tc, mavlink.MAV_CMD_DO_SET_MODE, conf, p1, p2, NAN, 0, 0, 0, 0)
        if v == 2:      # SET_MESSAGE_INTERVAL / REQUEST_MESSAGE with NaN or absurd ids
            cmd = r.choice((mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE))
            p1 = r.choice((NAN, INF, -5.0, 1e9, 16777216.0))
            p2 = r.choice((NAN, 0.0, INF)) if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL else NAN
            return m.command_long_encode(ts, tc, cmd, conf, p1, p2, NAN, NAN, NAN, NAN, NAN)
        if v == 3:      # an id no dialect defines, all parameters NaN
            return m.command_long_encode(ts, tc, r.choice(unused_command_ids()), conf, *([NAN] * 7))
        if v == 4:      # COMMAND_INT: ARM with bad p1, DO_SET_MODE with NaN
            cmd = r.choice((mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_SET_MODE))
            return m.command_int_encode(ts, tc, r.randrange(256), cmd, 0, 0, NAN, NAN, NAN, NAN,
                                        r.randint(-2**31, 2**31 - 1), r.randint(-2**31, 2**31 - 1), NAN)
        # SET_MODE message with a custom mode that no autopilot defines and base_mode without the custom flag
        return m.set_mode_encode(ts, r.choice((0, 2, 4, 0xFE)), r.choice((0xFFFFFFFF, 0xEE000000, 0x00FF0000)))

    def _bad_param(self):
        r, m, ts, tc = self.rng, self.mav, self.ts, self.tc
        v = r.randrange(5)
        if v <= 1:
            return m.param_set_encode(ts, tc, r.choice(KNOWN_PARAMS), self._bad(),
                                      r.choice((mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32,
                                                mavlink.MAV_PARAM_TYPE_UINT8)))
        if v == 2:      # known name, undefined param_type, NaN
            return m.param_set_encode(ts, tc, r.choice(KNOWN_PARAMS), NAN, r.choice((0, 11, 200, 255)))
        if v == 3:      # unknown / non-ASCII / empty names
            name = r.choice((b"", bytes(r.randrange(128, 256) for _ in range(16)),
                             bytes(r.randrange(33, 127) for _ in range(r.randint(1, 16))), b"\x00ABC"))
            return m.param_set_encode(ts, tc, name, r.choice((NAN, 1.0, 1e30)), r.randrange(256))
        name = r.choice((b"", bytes(r.randrange(256) for _ in range(16)), r.choice(KNOWN_PARAMS)))
        return m.param_request_read_encode(ts, tc, name, r.choice((-2, -1, 32767, 10000)))

    def _bad_telemetry(self):
        r, m = self.rng, self.mav
        t = r.randrange(1 << 32)
        v = r.randrange(8)
        if v == 0:
            f = [0.0] * 6
            for i in r.sample(range(6), r.randint(1, 6)):
                f[i] = self._bad()
            return m.local_position_ned_encode(t, *f)
        if v == 1:
            f = [0.0] * 6
            for i in r.sample(range(6), r.randint(1, 6)):
                f[i] = r.choice((NAN, INF, -INF, 1e30))
            return m.attitude_encode(t, *f)
        if v == 2:
            q = r.choice(([NAN, 0, 0, 0], [INF, 0, 0, 0], [0.0, 0, 0, 0], [2.0, 0, 0, 0], [0.5, 0.5, 0, 0]))
            return m.attitude_quaternion_encode(t, *q, r.choice((0.0, NAN)), 0.0, 0.0)
        if v == 3:
            return m.odometry_encode(t * 1000, 1, 8, self._bad(), 0.0, NAN, [NAN, 0, 0, 0], NAN, 0, 0, 0, 0, INF,
                                     [NAN] * 21, [NAN] * 21)
        if v == 4:
            return m.highres_imu_encode(t * 1000, *([NAN] * 13), 0xFFFF)
        if v == 5:
            return m.param_value_encode(r.choice(KNOWN_PARAMS), self._bad(), mavlink.MAV_PARAM_TYPE_REAL32,
                                        r.randrange(65536), r.randrange(65536))
        if v == 6:
            return m.extended_sys_state_encode(r.choice((5, 200, 255)), r.choice((5, 7, 200, 255)))
        return m.sys_status_encode(*([0xFFFFFFFF] * 3), 65535, 65535, 32767, 127, 65535, 65535, 65535, 65535,
                                   65535, 65535)

    def _harmful(self, ts, tc):
        """A valid message a receiver would obey if it came from its controller and was addressed to it."""
        r, m = self.rng, self.mav
        t = r.randrange(1 << 32)
        v = r.randrange(10)
        if v == 0:
            return m.command_long_encode(ts, tc, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, FORCE_ARM, 0, 0, 0, 0, 0)
        if v == 1:
            return m.command_long_encode(ts, tc, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, NAN, NAN, NAN, NAN)
        if v == 2:
            return m.command_long_encode(ts, tc, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0)
        if v == 3:      # PX4 AUTO.LAND / ArduPilot LAND
            return r.choice((m.command_long_encode(ts, tc, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6, 0, 0, 0, 0),
                             m.command_long_encode(ts, tc, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 9, 0, 0, 0, 0, 0)))
        if v == 4:      # SET_MODE has no target_component: a foreign address must be another system
            if ts == self.ts and tc not in (0, self.tc):
                ts = self._other_sys()
            return m.set_mode_encode(ts, 1, r.choice((0x06040000, 9)))
        if v == 5:      # 60 degrees roll, full thrust
            return m.set_attitude_target_encode(t, ts, tc, RATES_IGNORE, _q_from_euler(1.05, 0.0, 0.0), 0, 0, 0, 1.0)
        if v == 6:
            return m.set_attitude_target_encode(t, ts, tc, ATT_IGNORE, [1, 0, 0, 0], 6.0, -6.0, 3.0, 0.0)
        if v == 7:
            return m.set_position_target_local_ned_encode(t, ts, tc, 1, POS_ONLY, 50.0, -50.0, -30.0,
                                                          0, 0, 0, 0, 0, 0, 0, 0)
        if v == 8:
            return m.param_set_encode(ts, tc, r.choice((b"COM_OF_LOSS_T", b"GUID_TIMEOUT", b"MPC_THR_HOVER")),
                                      0.1, mavlink.MAV_PARAM_TYPE_REAL32)
        return m.setup_signing_encode(ts, tc, list(self.rng.randbytes(32)), r.randrange(1 << 40))

    def _wrong_telemetry(self):
        """Valid telemetry a controller would act on if it trusted the source (stays valid content)."""
        r, m = self.rng, self.mav
        t = r.randrange(1 << 32)
        v = r.randrange(5)
        if v == 0:
            return m.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, r.choice((mavlink.MAV_AUTOPILOT_PX4,
                                      mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)), 1, r.choice((0x03040000, 9, 0)), 3)
        if v == 1:
            return m.local_position_ned_encode(t, 100.0, -100.0, -50.0, 10.0, 10.0, 5.0)
        if v == 2:
            return m.attitude_encode(t, 3.1, 0.0, 0.0, 5.0, 0.0, 0.0)
        if v == 3:
            return m.attitude_quaternion_encode(t, 0.0, 1.0, 0.0, 0.0, 5.0, 0.0, 0.0)
        return m.command_ack_encode(r.choice((mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_SET_MODE,
                                              mavlink.MAV_CMD_NAV_LAND)), mavlink.MAV_RESULT_DENIED, 0, 0,
                                    self.controller[0], self.controller[1])

    def _other_target(self):
        return self._harmful(*self._foreign_target())

    def _other_source(self):
        """Wrong telemetry from another system, or from the target system's non-autopilot components."""
        msg = self._wrong_telemetry()
        if self.rng.random() < 0.5:
            src = (self._other_sys(), self.rng.choice((1, self.tc, self._other_comp())))
        else:
            src = (self.ts, self._other_comp())
        return msg, src

    def _safe_frame(self) -> bytes:
        """One packed frame from the safe pool (role-restricted)."""
        kind = self.rng.choice(self.content)
        if kind == "other_source":
            msg, src = self._other_source()
            return self._pack(msg, src)
        if kind == "bad_telemetry":
            return self._pack(self._bad_telemetry(), (self.ts, self.tc))
        return self._pack(getattr(self, "_" + kind)())

    def _safe_msg(self):
        kind = self.rng.choice(self.content)
        if kind == "other_source":
            return self._other_source()
        if kind == "bad_telemetry":
            return self._bad_telemetry(), (self.ts, self.tc)
        return getattr(self, "_" + kind)(), None
