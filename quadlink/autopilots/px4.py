"""PX4 (multicopter), as a client sees it and as sim_vehicle impersonates it.

Facts:
- HEARTBEAT.autopilot = MAV_AUTOPILOT_PX4 (12). custom_mode = main << 16 | sub << 24 (px4_custom_mode.h); the
  numbers and names are pymavlink's (mavutil.PX4_CUSTOM_MAIN_MODE_*, PX4_CUSTOM_SUB_MODE_AUTO_*, px4_map).
  DO_SET_MODE(param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = main, param3 = sub).
- OFFBOARD is entered (and armed in) only while setpoints stream (> 2 Hz); stream loss for COM_OF_LOSS_T
  triggers COM_OBL_RC_ACT. Land with MAV_CMD_NAV_LAND (-> AUTO.LAND); hold is AUTO.LOITER.
- Parameters: INT32 values travel bytewise (the int's bits as a float32; MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_
  BYTEWISE). Hover thrust MPC_THR_HOVER (0..1).
- SET_ATTITUDE_TARGET.thrust: normalized collective thrust 0..1. SET_ACTUATOR_CONTROL_TARGET was dropped in
  PX4 1.14 (PX4-Autopilot PR #20837): acted on up to 1.13.
- SITL default home: 47.397742 N, 8.545594 E, 488 m AMSL (Zurich; PX4_HOME_LAT/LON/ALT).
"""
from __future__ import annotations

import math

from quadlink.autopilots.base import AutopilotProfile, PymavlinkModes, register
from quadlink.link import mavlink as ml

mavutil = PymavlinkModes      # pymavlink.mavutil's mode tables (base.py)

AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
# pymavlink's numbers -> names (main modes, and AUTO's sub modes)
MAIN_NAMES = {getattr(mavutil, k): k[len("PX4_CUSTOM_MAIN_MODE_"):] for k in dir(mavutil)
              if k.startswith("PX4_CUSTOM_MAIN_MODE_")}
AUTO_SUB_NAMES = {getattr(mavutil, k): k[len("PX4_CUSTOM_SUB_MODE_AUTO_"):] for k in dir(mavutil)
                  if k.startswith("PX4_CUSTOM_SUB_MODE_AUTO_")}
# sim_vehicle behaviour -> the pymavlink px4_map mode it reports
REPORTED_AS = {"HOLD": "LOITER", "TAKEOFF": "TAKEOFF", "LAND": "LAND", "RTL": "RTL", "OFFBOARD": "OFFBOARD",
               "POSCTL": "POSCTL", "ALTCTL": "ALTCTL"}
# Default stream rates (src/modules/mavlink/mavlink_main.cpp, Mavlink::configure_streams_to_default): PX4 SITL
# starts its offboard API link (udp 14540) in MAVLINK_MODE_ONBOARD and its GCS link (udp 14550) in
# MAVLINK_MODE_NORMAL; sim_vehicle's first --out link is the onboard one, every further one a normal link.
# "unlimited" (GPS_RAW_INT on ONBOARD: every new GPS sample) is the simulated GPS rate, 10 Hz.
GPS_HZ = 10.0
ONBOARD_HZ = {
    "HEARTBEAT": 1.0, "ATTITUDE": 100.0, "ATTITUDE_QUATERNION": 50.0, "LOCAL_POSITION_NED": 30.0,
    "GLOBAL_POSITION_INT": 50.0, "ODOMETRY": 30.0, "HIGHRES_IMU": 50.0, "SYS_STATUS": 5.0,
    "EXTENDED_SYS_STATE": 5.0, "HOME_POSITION": 0.5, "GPS_RAW_INT": GPS_HZ, "BATTERY_STATUS": 0.5,
    "VFR_HUD": 10.0, "SERVO_OUTPUT_RAW": 10.0, "ATTITUDE_TARGET": 10.0,
}
NORMAL_HZ = {
    "HEARTBEAT": 1.0, "ATTITUDE": 15.0, "LOCAL_POSITION_NED": 1.0, "GLOBAL_POSITION_INT": 5.0, "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0, "HOME_POSITION": 0.5, "GPS_RAW_INT": 1.0, "BATTERY_STATUS": 0.5, "VFR_HUD": 4.0,
    "SERVO_OUTPUT_RAW": 1.0, "ATTITUDE_TARGET": 2.0,
}
_AUTO_FLAGS = ml.MAV_MODE_FLAG_AUTO_ENABLED | ml.MAV_MODE_FLAG_GUIDED_ENABLED | ml.MAV_MODE_FLAG_STABILIZE_ENABLED


def custom(main: int, sub: int = 0) -> int:
    return (int(main) << 16) | (int(sub) << 24)


def main_sub(custom_mode: int) -> tuple:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def _mapped(name: str) -> int:
    _base, main, sub = mavutil.px4_map[name]
    return custom(main, sub)


# the modes a client may arm and take over from: MANUAL ALTCTL POSCTL ACRO OFFBOARD STABILIZED, AUTO.READY, Hold
_ARMABLE_MAIN = {mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL, mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL,
                 mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, mavutil.PX4_CUSTOM_MAIN_MODE_ACRO,
                 mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD, mavutil.PX4_CUSTOM_MAIN_MODE_STABILIZED}
_ARMABLE_AUTO_SUB = {mavutil.PX4_CUSTOM_SUB_MODE_AUTO_READY, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER}


class PX4(AutopilotProfile):
    name = "px4"
    label = "PX4"
    mav_autopilot = ml.MAV_AUTOPILOT_PX4
    sw_version = (1, 15, 0)
    # PX4's AUTOPILOT_VERSION capabilities minus FTP / FENCE / RALLY (not implemented by sim_vehicle)
    caps = (ml.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | ml.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | ml.MAV_PROTOCOL_CAPABILITY_MISSION_INT | ml.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | ml.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | ml.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
    inner_response_model = "px4"        # mc_att_control P + mc_rate_control PID (quadlink/offboard/inner.py)
    home = (47.397742, 8.545594, 488.0)
    param_bytewise = True
    param_column = "px4"
    hover_thrust_param = "MPC_THR_HOVER"
    offboard_loss_param = "COM_OF_LOSS_T"
    land_with_command = True
    actuator_max_version = (1, 13)
    thrust_meaning = "normalized collective thrust 0..1"
    thrust_setup_params = ()
    boot_mode = "HOLD"
    after_takeoff_mode = "HOLD"
    arm_mode_switch = {"LAND": "HOLD", "RTL": "HOLD"}
    armable_modes = None
    stream_modes = ("OFFBOARD",)
    setpoint_modes = None
    attitude_only_modes = ()
    position_frames = (ml.MAV_FRAME_LOCAL_NED, ml.MAV_FRAME_BODY_NED)
    rates_all_or_none = False
    thrust_min_as_thrust = 0.0
    target_ends_mode: dict = {}
    reposition_hold_mode = "HOLD"
    reposition_modes = ()
    extra_sensor_health = 0
    request_data_stream = False
    mission_home_at_seq0 = False      # PX4's mission has no home item

    # ---------------------------------------------------------------------- client
    def mode_name(self, custom_mode):
        main, sub = main_sub(custom_mode)
        if main == AUTO:
            return "AUTO." + AUTO_SUB_NAMES.get(sub, f"SUB{sub}")
        return MAIN_NAMES.get(main, f"MAIN{main}")

    def mode_key(self, custom_mode):
        main, sub = main_sub(custom_mode)
        return (main, sub if main == AUTO else 0)

    def set_mode_params(self, custom_mode):
        return main_sub(custom_mode)

    def offboard_mode(self, gps=True):
        return _mapped("OFFBOARD")

    def land_mode(self):
        return _mapped("LAND")

    def hold_mode(self):
        return _mapped("LOITER")

    def armable(self, custom_mode):
        main, sub = main_sub(custom_mode)
        return main in _ARMABLE_MAIN or (main == AUTO and sub in _ARMABLE_AUTO_SUB)

    # ---------------------------------------------------------------------- vehicle
    def custom_mode(self, mode):
        return _mapped(REPORTED_AS[mode])

    def decode_mode(self, base_mode, custom_main, custom_sub):
        if not int(base_mode) & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        key = (int(custom_main), int(custom_sub or 0))
        if key[0] == AUTO and key[1] == mavutil.PX4_CUSTOM_SUB_MODE_AUTO_READY:
            return "HOLD"
        return _BEHAVIOUR_OF_KEY.get(key if key[0] == AUTO else (key[0], 0))

    def decode_set_mode(self, base_mode, custom_mode):
        return self.decode_mode(base_mode, *main_sub(custom_mode))

    def base_mode(self, mode, armed):
        b = ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            b |= ml.MAV_MODE_FLAG_SAFETY_ARMED
        if mode in ("HOLD", "TAKEOFF", "LAND", "RTL"):
            b |= _AUTO_FLAGS
        elif mode == "OFFBOARD":
            b |= ml.MAV_MODE_FLAG_GUIDED_ENABLED | ml.MAV_MODE_FLAG_STABILIZE_ENABLED
        else:                                   # POSCTL / ALTCTL
            b |= ml.MAV_MODE_FLAG_STABILIZE_ENABLED | ml.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        return b

    def default_stream_hz(self, link_index):
        return dict(ONBOARD_HZ if link_index == 0 else NORMAL_HZ)

    def landed_disarm_delay_s(self, params):
        return params["disarm_land"]           # COM_DISARM_LAND

    def takeoff_alt_m(self, mode, param7, home_alt_m, default_alt_m):
        # param7 is AMSL; NaN or below 0.5 m above home: MIS_TAKEOFF_ALT
        rel = param7 - home_alt_m if math.isfinite(param7) else math.nan
        return rel if math.isfinite(rel) and rel >= 0.5 else default_alt_m


_BEHAVIOUR_OF_KEY = {PX4().mode_key(_mapped(m)): b for b, m in REPORTED_AS.items()}

register(PX4())
