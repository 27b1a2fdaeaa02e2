"""The vehicle's personality is the autopilot profile it impersonates (quadlink.autopilots: px4.py,
ardupilot.py, one module per autopilot, shared with `quadlink fly`).

What the vehicle reads from it: HEARTBEAT identity (mav_autopilot, base_mode, custom_mode of each onboard
behaviour, system_status), AUTOPILOT_VERSION (sw_version, caps), the parameter names (param_column) and the
INT encoding (encode_int / decode_int), the SITL default home, and the behaviour rules (boot/after-takeoff
modes, arming, which modes take setpoints, thrust meaning, takeoff/reposition/landing rules). Internal mode
names (one per onboard behaviour, sim_vehicle.modes):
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

from quadlink import autopilots

Personality = autopilots.AutopilotProfile


def personality(name: str) -> Personality:
    """The registered profile called `name`; one-line ValueError naming the known ones otherwise."""
    return autopilots.by_name(name)
