"""Safety rules of `quadlink fly` (issue 4 "Safety"), each a small pure check the flight loop calls.

- Stale telemetry: no ATTITUDE / LOCAL_POSITION_NED for longer than `stale_s` (default 0.5 s, 1 s on a lockstep
  vehicle; our monotonic clock, so it also fires when a lockstep vehicle stops) -> stop commanding, ask the vehicle
  to hold/land, exit non-zero with the reason.
- Geofence: the target must lie inside a box around the start position (|dN|, |dE| <= box_m) and below a
  ceiling (height above start <= ceiling_m); refused before arming.
- Pre-arm: never arm a vehicle that is already armed, reports itself in the air (EXTENDED_SYS_STATE
  landed_state != ON_GROUND, or HEARTBEAT system_status ACTIVE/CRITICAL), or is in a mode we do not expect
  (e.g. a mission, RTL, LAND).
- Ctrl-C: the first SIGINT asks for a landing (the flight loop then lands and exits 130); the second one
  exits at once (the vehicle's own offboard-loss failsafe takes over, reference §1.2 COM_OF_LOSS_T).
"""
from __future__ import annotations

import math
import signal
from dataclasses import dataclass

from quadlink.link import mavlink
from quadlink.offboard.detect import Vehicle
from quadlink.sim.monitor import EXIT_ABORTED


class FlightAbort(Exception):
    """The flight cannot continue; str(e) is the reason, `code` the exit status."""

    def __init__(self, reason: str, code: int = EXIT_ABORTED, land: bool = True):
        super().__init__(reason)
        self.code, self.land = code, land


@dataclass(frozen=True)
class Fence:
    box_m: float = 50.0         # half-width of the horizontal box around the start position [m]
    ceiling_m: float = 30.0     # highest allowed target height above the start position [m]
    floor_m: float = 0.0        # lowest allowed target height above the start position [m]

    def check(self, start_xyz, target_xyz) -> str | None:
        """Paper-frame start and target (z up). None if allowed, else the reason."""
        if not all(math.isfinite(v) for v in target_xyz):
            return f"target {tuple(target_xyz)} is not finite"
        dx, dy = target_xyz[0] - start_xyz[0], target_xyz[1] - start_xyz[1]
        h = target_xyz[2] - start_xyz[2]
        if abs(dx) > self.box_m or abs(dy) > self.box_m:
            return (f"target is {max(abs(dx), abs(dy)):.1f} m from the start horizontally, outside the "
                    f"{self.box_m:g} m geofence box (--fence-box)")
        if h > self.ceiling_m:
            return f"target is {h:.1f} m above the start, above the {self.ceiling_m:g} m ceiling (--ceiling)"
        if h < self.floor_m:
            return f"target is {h:.1f} m above the start, below the {self.floor_m:g} m floor (into the ground)"
        return None


def prearm_refusal(vehicle: Vehicle, heartbeat, landed_state) -> str | None:
    """None if it is safe to arm and take over, else the reason."""
    if heartbeat is None:
        return "no heartbeat from the autopilot"
    if heartbeat.armed:
        return "the vehicle is already armed: refusing to take over a vehicle that may be flying"
    if landed_state is not None and landed_state not in (mavlink.MAV_LANDED_STATE_ON_GROUND,
                                                         mavlink.MAV_LANDED_STATE_UNDEFINED):
        names = {2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}
        return f"the vehicle reports landed_state {names.get(landed_state, landed_state)}: never arm in the air"
    if heartbeat.system_status in (mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_CRITICAL,
                                   mavlink.MAV_STATE_EMERGENCY, mavlink.MAV_STATE_FLIGHT_TERMINATION):
        names = {mavlink.MAV_STATE_ACTIVE: "ACTIVE", mavlink.MAV_STATE_CRITICAL: "CRITICAL",
                 mavlink.MAV_STATE_EMERGENCY: "EMERGENCY", mavlink.MAV_STATE_FLIGHT_TERMINATION: "TERMINATION"}
        return f"the vehicle reports system_status {names[heartbeat.system_status]}: not safe to arm"
    if not vehicle.armable_mode(heartbeat.custom_mode):
        return (f"the vehicle is in {vehicle.mode_name(heartbeat.custom_mode)}, not a mode this "
                f"controller expects to take over from (switch it to a manual/hold mode first)")
    return None


class Interrupt:
    """SIGINT -> flags; installed for the duration of a flight (`with Interrupt() as intr:`)."""

    def __init__(self):
        self.count = 0
        self._old = None

    def _handler(self, signum, frame):
        self.count += 1
        if self.count >= 2:
            raise KeyboardInterrupt

    def __enter__(self):
        try:
            self._old = signal.signal(signal.SIGINT, self._handler)
        except ValueError:            # not the main thread (e.g. a test harness): no handler
            self._old = None
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False

    @property
    def requested(self) -> bool:
        return self.count > 0
