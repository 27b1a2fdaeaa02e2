"""What an autopilot is, to quadlink: the profile both `quadlink fly` (the client) and `sim_vehicle` (the
bundled vehicle that impersonates it) read, and the registry that finds one.

A profile is a class with the attributes in PROFILE_ATTRIBUTES and the methods of AutopilotProfile. One module
per autopilot (quadlink/autopilots/px4.py, ardupilot.py) defines one and calls `register(...)`; the package
imports every module in it, so a new autopilot is one new file (docs/sim_vehicle.md, "Adding an autopilot").

Two vocabularies meet here:
- the autopilot's own: HEARTBEAT.custom_mode numbers and mode names, pymavlink's tables (pymavlink.mavutil:
  mode_mapping_acm, px4_map, PX4_CUSTOM_*_MODE_*; copied in PymavlinkModes, checked against mavutil by tests);
- sim_vehicle's internal behaviour names (one per onboard behaviour, sim_vehicle/modes.py): IDLE, HOLD,
  TAKEOFF, LAND, RTL, OFFBOARD, GUIDED, GUIDED_NOGPS, ALT_HOLD, POSHOLD, BRAKE, POSCTL, ALTCTL.
  `custom_mode(behaviour)` / `decode_mode(...)` translate between them.

The bundled vehicle's identity (AUTOPILOT_VERSION vendor/product id) is not an autopilot: it lives here too,
since both sides need it and it is the same in every personality.
"""
from __future__ import annotations

import struct

from quadlink.link import mavlink as ml

# The bundled sim_vehicle identifies itself in AUTOPILOT_VERSION with the pid.codes open-source vendor id and
# its own product id; it acts on SET_ACTUATOR_CONTROL_TARGET in every personality (docs/sim_vehicle.md).
SIM_VENDOR_ID, SIM_PRODUCT_ID = 0x1209, 0x5156

_F = struct.Struct("<f")
_I = struct.Struct("<i")
_U = struct.Struct("<I")
_UNSIGNED_TYPES = frozenset((ml.MAV_PARAM_TYPE_UINT8, ml.MAV_PARAM_TYPE_UINT16, ml.MAV_PARAM_TYPE_UINT32))
INT_PARAM_TYPES = _UNSIGNED_TYPES | {ml.MAV_PARAM_TYPE_INT8, ml.MAV_PARAM_TYPE_INT16, ml.MAV_PARAM_TYPE_INT32}


def decode_param(value: float, param_type: int, bytewise: bool):
    """PARAM_VALUE.param_value -> Python value: a float for the REAL types; an int for the integer types, read
    as the float32's bit pattern (bytewise, PX4; unsigned types unsigned) or as a C cast (ArduPilot)."""
    if param_type not in INT_PARAM_TYPES:
        return float(value)
    if not bytewise:
        return int(round(value))
    return (_U if param_type in _UNSIGNED_TYPES else _I).unpack(_F.pack(value))[0]

# Every profile defines all of these (checked by register(); tests/test_autopilots.py compares them).
PROFILE_ATTRIBUTES = (
    # identity
    "name", "label", "mav_autopilot", "sw_version", "caps", "home",
    # parameters
    "param_bytewise", "param_column", "hover_thrust_param", "offboard_loss_param",
    # client: modes and rules
    "land_with_command", "actuator_max_version", "thrust_meaning", "thrust_setup_params",
    # vehicle: behaviour rules
    "boot_mode", "after_takeoff_mode", "arm_mode_switch", "armable_modes", "stream_modes",
    "setpoint_modes", "attitude_only_modes", "position_frames", "rates_all_or_none", "thrust_min_as_thrust",
    "target_ends_mode", "reposition_hold_mode", "reposition_modes", "extra_sensor_health",
    "request_data_stream", "mission_home_at_seq0",
)


class CommandRefused(Exception):
    """A command the profile's rules refuse: `result` is the MAV_RESULT, str() the reason."""

    def __init__(self, result: int, reason: str):
        super().__init__(reason)
        self.result = result


class AutopilotProfile:
    """Base class: the shared parts; subclasses set the attributes in PROFILE_ATTRIBUTES and the mode tables."""

    # identity -----------------------------------------------------------------------------------------------
    name = ""                    # --autopilot value
    label = ""                   # for people ("PX4")
    mav_autopilot = -1           # HEARTBEAT.autopilot (MAV_AUTOPILOT_*)
    sw_version: tuple[int, int, int] = (0, 0, 0)   # what the bundled vehicle reports in AUTOPILOT_VERSION
    caps = 0                     # MAV_PROTOCOL_CAPABILITY_* the bundled vehicle advertises
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)   # this autopilot's SITL default home (lat deg, lon deg, alt m AMSL)
    # parameters ---------------------------------------------------------------------------------------------
    param_bytewise = True        # INT params travel as float32 bit patterns (PX4) or as a C cast (ArduPilot)
    param_column = ""            # the ParamDef column with this autopilot's parameter names (sim_vehicle/params.py)
    hover_thrust_param = ""      # normalized hover thrust, 0..1 (thrust scaling of attitude/rates outputs)
    offboard_loss_param = ""     # the setpoint-stream loss timeout [s]
    # client rules -------------------------------------------------------------------------------------------
    land_with_command = True     # land with MAV_CMD_NAV_LAND (else: switch to land_mode)
    actuator_max_version: tuple[int, int] | None = None   # newest (major, minor) that acts on SET_ACTUATOR_CONTROL_TARGET; None = never
    thrust_meaning = ""          # what SET_ATTITUDE_TARGET.thrust means here (log line, docs)
    thrust_setup_params: tuple[tuple[str, float], ...] = ()   # (name, value) PARAM_SETs that make it mean thrust (the demo sets them)
    # vehicle (sim_vehicle) rules, in behaviour names --------------------------------------------------------
    boot_mode = "HOLD"
    after_takeoff_mode = "HOLD"
    mission_home_at_seq0 = False  # the mission list's item 0 is the home position (ArduPilot), sim_vehicle/missions.py
    inner_response_model = ""    # quadlink.offboard.inner model of its attitude/rate response ("" = generic defaults)
    thrust_target_boosted_by_lean = False   # it divides an attitude target's thrust by cos(lean) itself
    arm_mode_switch: dict[str, str] = {}   # arming in this mode first switches to that one (PX4: LAND/RTL -> HOLD)
    armable_modes: tuple[str, ...] | None = None   # None = any mode
    stream_modes: tuple[str, ...] = ()   # modes that can be entered or armed in only while setpoints stream (PX4 OFFBOARD)
    setpoint_modes: tuple[str, ...] | None = None   # modes that act on setpoints (None = every mode takes the stream)
    attitude_only_modes: tuple[str, ...] = ()   # modes that accept only SET_ATTITUDE_TARGET
    position_frames: tuple[int, ...] = (ml.MAV_FRAME_LOCAL_NED, ml.MAV_FRAME_BODY_NED)   # SET_POSITION_TARGET frames
    rates_all_or_none = False    # SET_ATTITUDE_TARGET: a partial set of body rates is refused
    thrust_min_as_thrust = 0.0   # lowest SET_ATTITUDE_TARGET.thrust accepted when it means thrust
    target_ends_mode: dict[str, str] = {}   # a new setpoint in this mode switches to that one (ArduPilot TAKEOFF -> GUIDED)
    reposition_hold_mode: str | None = None   # DO_REPOSITION: hold there in this mode; None = a position target ...
    reposition_modes: tuple[str, ...] = ()   # ... accepted only in these modes
    extra_sensor_health = 0      # SYS_STATUS health bits this autopilot sets beyond the sensors
    request_data_stream = False  # answers REQUEST_DATA_STREAM (ArduPilot) or ignores it (PX4)

    # ---------------------------------------------------------------------- client: HEARTBEAT.custom_mode
    def mode_name(self, custom_mode: int) -> str:
        raise NotImplementedError

    def mode_key(self, custom_mode: int) -> tuple:
        """What identifies the mode (two custom_mode values with the same key are the same mode)."""
        raise NotImplementedError

    def in_mode(self, custom_mode: int, wanted: int) -> bool:
        return self.mode_key(custom_mode) == self.mode_key(wanted)

    def set_mode_params(self, custom_mode: int) -> tuple:
        """MAV_CMD_DO_SET_MODE param2.. for this mode (param1 is MAV_MODE_FLAG_CUSTOM_MODE_ENABLED [| ARMED])."""
        raise NotImplementedError

    def offboard_mode(self, gps: bool = True) -> int:
        """custom_mode of the mode an offboard controller flies in."""
        raise NotImplementedError

    def land_mode(self) -> int:
        raise NotImplementedError

    def hold_mode(self) -> int:
        raise NotImplementedError

    def armable(self, custom_mode: int) -> bool:
        """True if a client may arm and take over from this mode (anything else is unexpected: refuse)."""
        raise NotImplementedError

    def thrust_refusal(self, read_param) -> str | None:
        """None if SET_ATTITUDE_TARGET.thrust means thrust here, else why not. read_param(name) -> value|None."""
        return None

    # ---------------------------------------------------------------------- parameters
    def encode_int(self, v: int) -> float:
        """An integer parameter value as the float PARAM_VALUE / PARAM_SET carry on this autopilot."""
        if self.param_bytewise:
            return _F.unpack(_I.pack(int(v)))[0]
        return float(int(v))

    def decode_int(self, f: float) -> int:
        """The INT32 value a PARAM_VALUE / PARAM_SET float carries on this autopilot (inverse of encode_int)."""
        return decode_param(f, ml.MAV_PARAM_TYPE_INT32, self.param_bytewise)

    def param_name(self, pdef) -> str | None:
        """The name a sim_vehicle ParamDef has on this autopilot (None: not shown here)."""
        return getattr(pdef, self.param_column)

    # ---------------------------------------------------------------------- vehicle: behaviours <-> modes
    def custom_mode(self, mode: str) -> int:
        """HEARTBEAT.custom_mode the bundled vehicle reports in behaviour `mode`."""
        raise NotImplementedError

    def decode_mode(self, base_mode: int, custom_main: float, custom_sub: float) -> str | None:
        """DO_SET_MODE params -> behaviour name, None if unknown/unsupported."""
        raise NotImplementedError

    def decode_set_mode(self, base_mode: int, custom_mode: int) -> str | None:
        """SET_MODE message fields -> behaviour name, None if unknown/unsupported."""
        raise NotImplementedError

    def base_mode(self, mode: str, armed: bool) -> int:
        raise NotImplementedError

    def mode_label(self, mode: str) -> str:
        """The autopilot's name for behaviour `mode` (STATUSTEXT "Mode ...")."""
        return self.mode_name(self.custom_mode(mode))

    def system_status(self, armed: bool, landed: bool, failsafe: bool) -> int:
        if failsafe and armed:
            return ml.MAV_STATE_CRITICAL
        if not armed:
            return ml.MAV_STATE_STANDBY
        return ml.MAV_STATE_ACTIVE

    def flight_sw_version(self) -> int:
        a, b, c = self.sw_version
        return (a << 24) | (b << 16) | (c << 8) | ml.FIRMWARE_VERSION_TYPE_OFFICIAL

    def default_stream_hz(self, link_index: int) -> dict[str, float]:
        """{message name: Hz} this autopilot streams on its link number link_index before anyone asks (missing:
        off); sim_vehicle starts each link with it (sim_vehicle/streams.py)."""
        raise NotImplementedError

    def landed_disarm_delay_s(self, params) -> float:
        """How long after touchdown the vehicle disarms; params: sim_vehicle's ParamTable (SI keys)."""
        raise NotImplementedError

    def attitude_thrust_is_thrust(self, params) -> bool:
        """True if SET_ATTITUDE_TARGET.thrust is thrust, False if a climb-rate command (ArduPilot, bit 3 clear)."""
        return True

    def takeoff_alt_m(self, mode: str, param7: float, home_alt_m: float, default_alt_m: float) -> float:
        """MAV_CMD_NAV_TAKEOFF altitude above home; raises CommandRefused."""
        raise NotImplementedError


class PymavlinkModes:
    """pymavlink.mavutil's mode tables (mode_mapping_acm, px4_map, PX4_CUSTOM_*_MODE_*), copied: importing
    mavutil for them cost every quadlink and sim_vehicle process ~0.1-0.3 s (it loads both full dialects, ssl
    and numpy). tests/test_mode_tables.py checks every entry, both ways, against the installed mavutil."""
    mode_mapping_acm = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                        7: "CIRCLE", 8: "POSITION", 9: "LAND", 10: "OF_LOITER", 11: "DRIFT", 13: "SPORT",
                        14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB",
                        20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG",
                        25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE", 29: "RATE_ACRO"}
    px4_map = {"MANUAL": (81, 1, 0), "STABILIZED": (81, 7, 0), "ACRO": (65, 5, 0), "RATTITUDE": (65, 8, 0),
               "ALTCTL": (81, 2, 0), "POSCTL": (81, 3, 0), "LOITER": (29, 4, 3), "MISSION": (29, 4, 4),
               "RTL": (29, 4, 5), "LAND": (29, 4, 6), "RTGS": (29, 4, 7), "FOLLOWME": (29, 4, 8),
               "OFFBOARD": (29, 6, 0), "TAKEOFF": (29, 4, 2)}
    PX4_CUSTOM_MAIN_MODE_MANUAL = 1
    PX4_CUSTOM_MAIN_MODE_ALTCTL = 2
    PX4_CUSTOM_MAIN_MODE_POSCTL = 3
    PX4_CUSTOM_MAIN_MODE_AUTO = 4
    PX4_CUSTOM_MAIN_MODE_ACRO = 5
    PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6
    PX4_CUSTOM_MAIN_MODE_STABILIZED = 7
    PX4_CUSTOM_MAIN_MODE_RATTITUDE = 8
    PX4_CUSTOM_SUB_MODE_OFFBOARD = 0
    PX4_CUSTOM_SUB_MODE_AUTO_READY = 1
    PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF = 2
    PX4_CUSTOM_SUB_MODE_AUTO_LOITER = 3
    PX4_CUSTOM_SUB_MODE_AUTO_MISSION = 4
    PX4_CUSTOM_SUB_MODE_AUTO_RTL = 5
    PX4_CUSTOM_SUB_MODE_AUTO_LAND = 6
    PX4_CUSTOM_SUB_MODE_AUTO_RTGS = 7
    PX4_CUSTOM_SUB_MODE_AUTO_FOLLOW_TARGET = 8


def version_tuple(flight_sw_version: int) -> tuple:
    """AUTOPILOT_VERSION.flight_sw_version (major<<24 | minor<<16 | patch<<8 | type) -> (major, minor, patch)."""
    v = int(flight_sw_version)
    return (v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF


# ------------------------------------------------------------------------------ registry
_BY_NAME: dict = {}


def register(profile: AutopilotProfile) -> AutopilotProfile:
    """Add a profile (an instance); one-line ValueError if it lacks an attribute or clashes with another."""
    own = [vars(k) for k in type(profile).__mro__ if k not in (AutopilotProfile, object)] + [vars(profile)]
    missing = [a for a in PROFILE_ATTRIBUTES if not any(a in d for d in own)]
    if missing:
        raise ValueError(f"autopilot profile {type(profile).__name__} does not set {', '.join(missing)}")
    if not profile.name:
        raise ValueError(f"autopilot profile {type(profile).__name__} has an empty name")
    for other in _BY_NAME.values():
        if other.name != profile.name and other.mav_autopilot == profile.mav_autopilot:
            raise ValueError(f"autopilot profile {profile.name!r}: HEARTBEAT autopilot {profile.mav_autopilot} "
                             f"is already {other.name!r}")
    _BY_NAME[profile.name] = profile
    return profile


def unregister(name: str) -> None:
    _BY_NAME.pop(name, None)


def names() -> tuple:
    return tuple(_BY_NAME)


def profiles() -> tuple:
    return tuple(_BY_NAME.values())


def by_name(name: str) -> AutopilotProfile:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"--autopilot must be one of {', '.join(_BY_NAME)}, got {name!r}") from None


def by_heartbeat(mav_autopilot: int) -> AutopilotProfile | None:
    """The profile of HEARTBEAT.autopilot, None if no profile claims it."""
    return next((p for p in _BY_NAME.values() if p.mav_autopilot == mav_autopilot), None)
