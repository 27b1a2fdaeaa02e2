"""PX4 vs ArduPilot: the identity and encodings a client uses to tell them apart.

Sources (../shared/reference/mavlink-protocol.md): PX4-MODE / PX4-HB (custom_mode = main<<16 | sub<<24,
base_mode flags, system_status), AP-GCS (ArduPilot base_mode, mode numbers), PYM / MAVSDK (mode tables),
ML-DOC parameter.md (PX4 bytewise vs ArduPilot C-cast INT32 encoding), PX4-AV / AP-GCS (capabilities).

Internal mode names (one per onboard behaviour, sim_vehicle.modes):
    IDLE      ArduPilot STABILIZE/ALT_HOLD without pilot input: nothing flown; holds if in the air
    HOLD      PX4 AUTO.LOITER, POSCTL, ALTCTL; ArduPilot LOITER, POSHOLD, BRAKE, ALT_HOLD
    TAKEOFF   PX4 AUTO.TAKEOFF   (ArduPilot takes off inside GUIDED: a sub-state of GUIDED)
    LAND      PX4 AUTO.LAND, ArduPilot LAND
    RTL       PX4 AUTO.RTL, ArduPilot RTL
    OFFBOARD  PX4 OFFBOARD
    GUIDED    ArduPilot GUIDED
    GUIDED_NOGPS  ArduPilot GUIDED_NOGPS (attitude targets only)
"""
from __future__ import annotations

import struct

from quadlink.link import mavlink as ml

_F = struct.Struct("<f")
_I = struct.Struct("<i")


class Personality:
    name = ""
    autopilot = 0
    caps = 0
    sw_version = (0, 0, 0)
    # mode name -> custom_mode, and the reverse (several custom modes may map onto one behaviour)
    modes: dict = {}
    boot_mode = "HOLD"

    def custom_mode(self, mode: str, sub: str | None = None) -> int:
        return self.modes[mode]

    def decode_mode(self, base_mode: int, custom_main: float, custom_sub: float) -> str | None:
        """DO_SET_MODE params / SET_MODE fields -> internal mode name, None if unknown/unsupported."""
        raise NotImplementedError

    def base_mode(self, mode: str, armed: bool) -> int:
        raise NotImplementedError

    def system_status(self, armed: bool, landed: bool, failsafe: bool) -> int:
        if failsafe and armed:
            return ml.MAV_STATE_CRITICAL
        if not armed:
            return ml.MAV_STATE_STANDBY
        return ml.MAV_STATE_ACTIVE

    def flight_sw_version(self) -> int:
        a, b, c = self.sw_version
        return (a << 24) | (b << 16) | (c << 8) | ml.FIRMWARE_VERSION_TYPE_OFFICIAL

    # parameter INT32 encoding
    def encode_int(self, v: int) -> float:
        raise NotImplementedError

    def decode_int(self, f: float) -> int:
        raise NotImplementedError

    def mode_label(self, mode: str) -> str:
        return mode


class PX4(Personality):
    name = "px4"
    autopilot = ml.MAV_AUTOPILOT_PX4
    sw_version = (1, 15, 0)
    # PX4-AV minus FTP / FENCE / RALLY, which we do not implement (reference §4.2), plus COMMAND_INT.
    caps = (ml.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | ml.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | ml.MAV_PROTOCOL_CAPABILITY_MISSION_INT | ml.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | ml.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | ml.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
    MAIN = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7}
    AUTO_SUB = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
    # internal mode -> (main, sub) reported in the heartbeat
    REPORT = {"HOLD": (4, 3), "TAKEOFF": (4, 2), "LAND": (4, 6), "RTL": (4, 5), "OFFBOARD": (6, 0),
              "POSCTL": (3, 0), "ALTCTL": (2, 0)}
    boot_mode = "HOLD"
    modes = {k: (m << 16) | (s << 24) for k, (m, s) in REPORT.items()}

    def decode_mode(self, base_mode, custom_main, custom_sub):
        if not int(base_mode) & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        main, sub = int(custom_main), int(custom_sub or 0)
        if main == 4:
            return {1: "HOLD", 2: "TAKEOFF", 3: "HOLD", 5: "RTL", 6: "LAND"}.get(sub)
        return {6: "OFFBOARD", 3: "POSCTL", 2: "ALTCTL"}.get(main)

    def base_mode(self, mode, armed):
        b = ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            b |= ml.MAV_MODE_FLAG_SAFETY_ARMED
        if mode in ("HOLD", "TAKEOFF", "LAND", "RTL"):
            b |= ml.MAV_MODE_FLAG_AUTO_ENABLED | ml.MAV_MODE_FLAG_GUIDED_ENABLED | ml.MAV_MODE_FLAG_STABILIZE_ENABLED
        elif mode == "OFFBOARD":
            b |= ml.MAV_MODE_FLAG_GUIDED_ENABLED | ml.MAV_MODE_FLAG_STABILIZE_ENABLED
        else:                                   # POSCTL / ALTCTL
            b |= ml.MAV_MODE_FLAG_STABILIZE_ENABLED | ml.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        return b

    def mode_label(self, mode):
        main, sub = self.REPORT[mode]
        if main == 4:
            return "AUTO." + {2: "TAKEOFF", 3: "LOITER", 5: "RTL", 6: "LAND"}[sub]
        return mode

    def encode_int(self, v):       # bytewise: the int32 bits reinterpreted as a float
        return _F.unpack(_I.pack(int(v)))[0]

    def decode_int(self, f):
        return _I.unpack(_F.pack(f))[0]


class ArduPilot(Personality):
    name = "ardupilot"
    autopilot = ml.MAV_AUTOPILOT_ARDUPILOTMEGA
    sw_version = (4, 5, 0)
    caps = (ml.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | ml.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | ml.MAV_PROTOCOL_CAPABILITY_MISSION_INT | ml.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | ml.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | ml.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    NUMBERS = {"STABILIZE": 0, "ALT_HOLD": 2, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9,
               "POSHOLD": 16, "BRAKE": 17, "GUIDED_NOGPS": 20}
    # ArduPilot mode name -> internal behaviour
    BEHAVIOUR = {"STABILIZE": "IDLE", "ALT_HOLD": "ALT_HOLD", "GUIDED": "GUIDED", "LOITER": "HOLD", "RTL": "RTL",
                 "LAND": "LAND", "POSHOLD": "POSHOLD", "BRAKE": "BRAKE", "GUIDED_NOGPS": "GUIDED_NOGPS"}
    boot_mode = "IDLE"
    modes = {"IDLE": 0, "ALT_HOLD": 2, "GUIDED": 4, "HOLD": 5, "RTL": 6, "LAND": 9, "POSHOLD": 16,
             "BRAKE": 17, "GUIDED_NOGPS": 20, "TAKEOFF": 4}

    def decode_mode(self, base_mode, custom_main, custom_sub):
        if not int(base_mode) & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        n = int(custom_main)
        for name, num in self.NUMBERS.items():
            if num == n:
                return self.BEHAVIOUR[name]
        return None

    def base_mode(self, mode, armed):
        b = (ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | ml.MAV_MODE_FLAG_STABILIZE_ENABLED
             | ml.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if mode in ("GUIDED", "GUIDED_NOGPS", "TAKEOFF", "HOLD", "RTL", "LAND", "POSHOLD", "BRAKE"):
            b |= ml.MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            b |= ml.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def mode_label(self, mode):
        num = self.modes[mode]
        return next(k for k, v in self.NUMBERS.items() if v == num)

    def encode_int(self, v):       # C cast
        return float(int(v))

    def decode_int(self, f):
        return int(round(f))


def personality(name: str) -> Personality:
    if name == "px4":
        return PX4()
    if name == "ardupilot":
        return ArduPilot()
    raise ValueError(f"--autopilot must be px4 or ardupilot, got {name!r}")
