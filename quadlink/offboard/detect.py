"""Which autopilot is this: PX4 or ArduPilot, from HEARTBEAT.autopilot (+ AUTOPILOT_VERSION); mode numbers.

Facts (reference §1.2, §2, §4.1):
- HEARTBEAT.autopilot: MAV_AUTOPILOT_PX4 = 12, MAV_AUTOPILOT_ARDUPILOTMEGA = 3; only component 1 counts.
- PX4 custom_mode = (main << 16) | (sub << 24); OFFBOARD = main 6; AUTO = main 4 with sub LOITER 3, LAND 6 ...
  DO_SET_MODE(param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = main, param3 = sub).
- ArduPilot Copter custom_mode = mode number: GUIDED 4, LAND 9, GUIDED_NOGPS 20 ...
  DO_SET_MODE(param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = number).
- AUTOPILOT_VERSION.flight_sw_version = major<<24 | minor<<16 | patch<<8 | type.
- SET_ACTUATOR_CONTROL_TARGET: dropped by PX4 >= 1.14 (PX4-#20837, MAVSDK-#2578); never handled by ArduPilot
  Copter. Capability bit 1024 (MAV_PROTOCOL_CAPABILITY_SET_ACTUATOR_TARGET, now RESERVED3) is how a vehicle
  says it accepts it; we require that bit and refuse PX4 >= 1.14 even if it is set. The bundled sim_vehicle
  (AUTOPILOT_VERSION vendor_id 0x1209, product_id 0x5156) accepts it in both personalities.
"""
from __future__ import annotations

from dataclasses import dataclass

from quadlink.link import mavlink

PX4, ARDUPILOT = "px4", "ardupilot"
AUTOPILOT_IDS = {mavlink.MAV_AUTOPILOT_PX4: PX4, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: ARDUPILOT}
CAP_SET_ACTUATOR_TARGET = 1024
CAP_SET_ATTITUDE_TARGET = mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET      # 64
# The bundled sim_vehicle identifies itself in AUTOPILOT_VERSION with the pid.codes open-source vendor id and
# its own product id (sim_vehicle/telemetry.py); it acts on SET_ACTUATOR_CONTROL_TARGET in both personalities.
SIM_VENDOR_ID, SIM_PRODUCT_ID = 0x1209, 0x5156

# PX4 (px4_custom_mode.h)
PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
            8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION", 11: "ALTITUDE_CRUISE"}
PX4_AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 7: "RTGS",
                8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"}
PX4_OFFBOARD = (6, 0)
PX4_LOITER = (4, 3)
PX4_LAND = (4, 6)
# ArduPilot Copter mode numbers
AP_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
            7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD",
            17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD",
            23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL"}
AP_GUIDED, AP_LAND, AP_GUIDED_NOGPS, AP_BRAKE = 4, 9, 20, 17

# modes from which we are willing to arm and take over (anything else is "unexpected": refuse)
PX4_ARMABLE_MAIN = {1, 2, 3, 5, 6, 7}                 # MANUAL ALTCTL POSCTL ACRO OFFBOARD STABILIZED
PX4_ARMABLE_AUTO_SUB = {1, 3}                          # AUTO.READY, AUTO.LOITER (Hold)
AP_ARMABLE = {0, 2, 4, 5, 16, 20}                      # STABILIZE ALT_HOLD GUIDED LOITER POSHOLD GUIDED_NOGPS


def px4_main_sub(custom_mode: int) -> tuple:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(autopilot: str, custom_mode: int) -> str:
    if autopilot == PX4:
        main, sub = px4_main_sub(custom_mode)
        name = PX4_MAIN.get(main, f"MAIN{main}")
        if main == 4:
            name += "." + PX4_AUTO_SUB.get(sub, f"SUB{sub}")
        return name
    return AP_MODES.get(custom_mode, f"MODE{custom_mode}")


def version_tuple(flight_sw_version: int) -> tuple:
    v = int(flight_sw_version)
    return (v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF


@dataclass
class Vehicle:
    """What we know about the autopilot we fly."""

    autopilot: str                 # PX4 | ARDUPILOT
    system: int
    component: int
    mav_type: int
    version: tuple | None = None   # (major, minor, patch) from AUTOPILOT_VERSION, None if it never came
    capabilities: int | None = None
    bundled_sim: bool = False      # AUTOPILOT_VERSION says: quadlink's own sim_vehicle

    @property
    def label(self) -> str:
        v = ".".join(map(str, self.version)) if self.version else "version unknown"
        name = "PX4" if self.autopilot == PX4 else "ArduPilot"
        if self.bundled_sim:
            name = f"sim_vehicle as {name}"
        return f"{name} ({v}), system {self.system} component {self.component}"

    def offboard_mode(self, gps: bool = True) -> tuple:
        """(custom main/number, sub) of the mode we fly in."""
        if self.autopilot == PX4:
            return PX4_OFFBOARD
        return (AP_GUIDED if gps else AP_GUIDED_NOGPS, 0)

    def in_mode(self, custom_mode: int, mode: tuple) -> bool:
        if self.autopilot == PX4:
            main, sub = px4_main_sub(custom_mode)
            return main == mode[0] and (main != 4 or sub == mode[1])
        return custom_mode == mode[0]

    def armable_mode(self, custom_mode: int) -> bool:
        if self.autopilot == PX4:
            main, sub = px4_main_sub(custom_mode)
            return main in PX4_ARMABLE_MAIN or (main == 4 and sub in PX4_ARMABLE_AUTO_SUB)
        return custom_mode in AP_ARMABLE

    def actuator_refusal(self) -> str | None:
        """None if SET_ACTUATOR_CONTROL_TARGET will be acted on, else the reason to refuse the actuator output."""
        if self.bundled_sim:
            return None
        if self.autopilot == PX4 and self.version is not None and self.version[:2] >= (1, 14):
            return (f"--output actuator needs SET_ACTUATOR_CONTROL_TARGET, which PX4 >= 1.14 drops silently "
                    f"(this vehicle runs PX4 {'.'.join(map(str, self.version))}; PX4-Autopilot PR #20837). "
                    f"Use --output attitude or --output rates")
        if self.capabilities is None:
            return ("--output actuator: the vehicle did not answer AUTOPILOT_VERSION, so it cannot be shown to "
                    "accept SET_ACTUATOR_CONTROL_TARGET; use --output attitude or --output rates")
        if not self.capabilities & CAP_SET_ACTUATOR_TARGET:
            who = "ArduPilot Copter" if self.autopilot == ARDUPILOT else "this PX4"
            return (f"--output actuator: {who} does not advertise SET_ACTUATOR_CONTROL_TARGET "
                    f"(AUTOPILOT_VERSION capability bit 1024); use --output attitude or --output rates")
        return None


def from_heartbeat(hb_msg_autopilot: int, system: int, component: int, mav_type: int,
                   forced: str = "auto") -> Vehicle:
    """Vehicle from the autopilot HEARTBEAT; `forced` (px4|ardupilot) overrides, 'auto' detects."""
    detected = AUTOPILOT_IDS.get(hb_msg_autopilot)
    if forced != "auto":
        if detected is not None and detected != forced:
            raise ValueError(f"--autopilot {forced} given but the vehicle's HEARTBEAT says "
                             f"{'PX4' if detected == PX4 else 'ArduPilot'} (autopilot={hb_msg_autopilot})")
        detected = forced
    if detected is None:
        raise ValueError(f"unsupported autopilot in HEARTBEAT (autopilot={hb_msg_autopilot}); "
                         f"this controller flies PX4 (12) and ArduPilot (3); use --autopilot px4|ardupilot to force")
    return Vehicle(detected, system, component, mav_type)
