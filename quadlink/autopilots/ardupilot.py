"""ArduPilot Copter, as a client sees it and as sim_vehicle impersonates it.

Facts:
- HEARTBEAT.autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA (3). custom_mode = the Copter mode number; numbers and names
  are pymavlink's mavutil.mode_mapping_acm. DO_SET_MODE(param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
  param2 = number). Offboard control happens in GUIDED (4) or GUIDED_NOGPS (20, attitude targets only); land by
  switching to LAND (9); hold is LOITER (5).
- SET_ATTITUDE_TARGET.thrust is thrust only with GUID_OPTIONS bit 3 ("SetAttitudeTarget interprets Thrust As
  Thrust"), then in [-1, 1]; otherwise a climb rate (0.5 = hold, 1 = +WPNAV_SPEED_UP, 0 = -WPNAV_SPEED_DN). Body
  rates all three or none. Attitude/rate targets older than GUID_TIMEOUT: level and hold altitude.
- Parameters: INT32 values travel as a C cast (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST). Hover throttle
  MOT_THST_HOVER (0..1). Copter never handles SET_ACTUATOR_CONTROL_TARGET.
- SITL default home: "CMAC", -35.363261, 149.165230, 584 m AMSL (Tools/autotest/locations.txt, the default
  location of sim_vehicle.py).
"""
from __future__ import annotations

import math

from quadlink.autopilots.base import AutopilotProfile, CommandRefused, PymavlinkModes, register
from quadlink.link import mavlink as ml

mavutil = PymavlinkModes      # pymavlink.mavutil's mode tables (base.py)

NAMES = dict(mavutil.mode_mapping_acm)                  # Copter mode number -> name (pymavlink)
NUMBERS = {name: n for n, name in NAMES.items()}
# ArduPilot mode -> sim_vehicle behaviour (the modes sim_vehicle implements)
BEHAVIOUR = {"STABILIZE": "IDLE", "ALT_HOLD": "ALT_HOLD", "GUIDED": "GUIDED", "LOITER": "HOLD", "RTL": "RTL",
             "LAND": "LAND", "POSHOLD": "POSHOLD", "BRAKE": "BRAKE", "GUIDED_NOGPS": "GUIDED_NOGPS"}
# behaviour -> the mode reported (ArduPilot takes off inside GUIDED)
REPORTED_AS = {**{b: m for m, b in BEHAVIOUR.items()}, "TAKEOFF": "GUIDED"}
# the modes a client may arm and take over from
_ARMABLE = {NUMBERS[m] for m in ("STABILIZE", "ALT_HOLD", "GUIDED", "LOITER", "POSHOLD", "GUIDED_NOGPS")}
_GUIDED_LIKE = ("GUIDED", "GUIDED_NOGPS", "TAKEOFF", "HOLD", "RTL", "LAND", "POSHOLD", "BRAKE")
GUID_OPTIONS_THRUST = 8                                 # GUID_OPTIONS bit 3
# Telemetry (libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp): every SRn_* stream group defaults to 1 Hz on
# every link until a ground station asks for more (REQUEST_DATA_STREAM per group, or SET_MESSAGE_INTERVAL).
STREAM_GROUPS = {
    ml.MAV_DATA_STREAM_RAW_SENSORS: ("HIGHRES_IMU",),
    ml.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE"),
    ml.MAV_DATA_STREAM_RC_CHANNELS: ("SERVO_OUTPUT_RAW",),
    ml.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    ml.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE", "ATTITUDE_QUATERNION"),
    ml.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    ml.MAV_DATA_STREAM_EXTRA3: ("BATTERY_STATUS", "ODOMETRY", "ACTUATOR_OUTPUT_STATUS", "HOME_POSITION"),
}
SR_DEFAULT_HZ = 1.0
DEFAULT_HZ = {"HEARTBEAT": 1.0, **{n: SR_DEFAULT_HZ for names in STREAM_GROUPS.values() for n in names}}


class ArduPilot(AutopilotProfile):
    name = "ardupilot"
    label = "ArduPilot"
    mav_autopilot = ml.MAV_AUTOPILOT_ARDUPILOTMEGA
    sw_version = (4, 5, 0)
    caps = (ml.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | ml.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | ml.MAV_PROTOCOL_CAPABILITY_MISSION_INT | ml.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | ml.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | ml.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    home = (-35.363261, 149.165230, 584.0)
    mission_home_at_seq0 = True       # ArduPilot keeps home as mission item 0 (AP_Mission)
    inner_response_model = "ardupilot"  # AC_AttitudeControl input shaping + sqrt controller (offboard/inner.py)
    thrust_target_boosted_by_lean = True  # GUIDED: set_throttle_out(thrust, apply_angle_boost=true) (ATC_ANGLE_BOOST)
    param_bytewise = False
    param_column = "ap"
    hover_thrust_param = "MOT_THST_HOVER"
    offboard_loss_param = "GUID_TIMEOUT"
    land_with_command = False
    actuator_max_version = None
    thrust_meaning = "normalized collective thrust 0..1 (GUID_OPTIONS bit 3 set)"
    thrust_setup_params = (("GUID_OPTIONS", float(GUID_OPTIONS_THRUST)),)
    boot_mode = "IDLE"
    after_takeoff_mode = "GUIDED"
    arm_mode_switch: dict = {}
    armable_modes = ("IDLE", "ALT_HOLD", "HOLD", "POSHOLD", "GUIDED", "GUIDED_NOGPS", "BRAKE")
    stream_modes = ()
    setpoint_modes = ("GUIDED", "GUIDED_NOGPS", "TAKEOFF")
    attitude_only_modes = ("GUIDED_NOGPS",)
    position_frames = (ml.MAV_FRAME_LOCAL_NED, ml.MAV_FRAME_LOCAL_OFFSET_NED, ml.MAV_FRAME_BODY_NED,
                       ml.MAV_FRAME_BODY_OFFSET_NED)
    rates_all_or_none = True
    thrust_min_as_thrust = -1.0
    target_ends_mode = {"TAKEOFF": "GUIDED"}
    reposition_hold_mode = None
    reposition_modes = ("GUIDED", "TAKEOFF")
    extra_sensor_health = ml.MAV_SYS_STATUS_GEOFENCE   # reported healthy (not breached) even when absent
    request_data_stream = True

    # ---------------------------------------------------------------------- client
    def mode_name(self, custom_mode):
        return NAMES.get(custom_mode, f"MODE{custom_mode}")

    def mode_key(self, custom_mode):
        return (int(custom_mode),)

    def set_mode_params(self, custom_mode):
        return (int(custom_mode),)

    def offboard_mode(self, gps=True):
        return NUMBERS["GUIDED" if gps else "GUIDED_NOGPS"]

    def land_mode(self):
        return NUMBERS["LAND"]

    def hold_mode(self):
        return NUMBERS["LOITER"]

    def armable(self, custom_mode):
        return custom_mode in _ARMABLE

    def thrust_refusal(self, read_param):
        opts = read_param("GUID_OPTIONS")
        if opts is None:
            return "cannot read GUID_OPTIONS: refusing to guess what SET_ATTITUDE_TARGET.thrust means on this ArduPilot"
        if not int(opts) & GUID_OPTIONS_THRUST:
            return (f"ArduPilot GUID_OPTIONS = {int(opts)}: bit 3 (value 8) is clear, so SET_ATTITUDE_TARGET.thrust "
                    "is a climb-rate command, not thrust. Set GUID_OPTIONS to include 8 (e.g. `quadlink fly --param "
                    "GUID_OPTIONS=8`, or `param set GUID_OPTIONS 8` in MAVProxy) and retry")
        return None

    # ---------------------------------------------------------------------- vehicle
    def custom_mode(self, mode):
        return NUMBERS[REPORTED_AS[mode]]

    def decode_mode(self, base_mode, custom_main, custom_sub):
        if not int(base_mode) & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return BEHAVIOUR.get(NAMES.get(int(custom_main)))

    def decode_set_mode(self, base_mode, custom_mode):
        return self.decode_mode(base_mode, custom_mode & 0xFFFF, 0)

    def base_mode(self, mode, armed):
        b = (ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | ml.MAV_MODE_FLAG_STABILIZE_ENABLED
             | ml.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if mode in _GUIDED_LIKE:
            b |= ml.MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            b |= ml.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def default_stream_hz(self, link_index):
        return dict(DEFAULT_HZ)

    def landed_disarm_delay_s(self, params):
        return 0.5

    def attitude_thrust_is_thrust(self, params):
        return bool(int(params["guid_options"]) & GUID_OPTIONS_THRUST)

    def takeoff_alt_m(self, mode, param7, home_alt_m, default_alt_m):
        # param7 is the altitude above home; only in GUIDED (where the takeoff runs)
        if mode not in ("GUIDED", "TAKEOFF"):
            raise CommandRefused(ml.MAV_RESULT_FAILED, "takeoff only in GUIDED")
        if not math.isfinite(param7) or param7 < 0.5:
            raise CommandRefused(ml.MAV_RESULT_DENIED, "takeoff altitude (param7) must be >= 0.5 m")
        return param7


register(ArduPilot())
