"""The flight's configuration (FlyConfig: what `quadlink fly` and the API were asked to do, with units) and its
result (FlightResult: exit code, reason, the log, the transitions and link statistics). Re-exported by
quadlink.offboard.flight."""
from __future__ import annotations

from dataclasses import dataclass, field

from typing import TYPE_CHECKING

from quadlink.core.params import Airframe, Gains
from quadlink.link import mavlink
from quadlink.offboard.safety import Fence

if TYPE_CHECKING:
    from quadlink.offboard import detect

@dataclass
class FlyConfig:
    connect: str = "udpin:0.0.0.0:14540"
    target: tuple = (10.0, 10.0, 10.0)       # paper frame (x, y, z up) [m], relative to the start position
    yaw_rad: float | None = 0.0               # paper yaw (CCW from x, i.e. from North towards West); None = keep
                                              # the heading the vehicle has at the step start
    output: str = "attitude"
    controller: str = "smc"                   # quadlink.control.make_controller name: smc | pid
    autopilot: str = "auto"
    rate_hz: float = 250.0
    hold_s: float = 5.0
    land: bool = True
    log: str | None = None
    out: str | None = None
    stale_s: float | None = None              # staleness limit [s, wall]; None: 0.5, on a lockstep vehicle 1 (loop.py)
    fence: Fence = field(default_factory=Fence)
    hover_throttle: float | None = None       # override of MPC_THR_HOVER / MOT_THST_HOVER
    set_params: tuple = ()                    # (name, value) PARAM_SETs before arming
    min_step_s: float = 0.0                   # record at least this long from the step start (demo: 20 s)
    arrive_tol_m: float = 0.1
    step_timeout_s: float = 120.0             # vehicle time allowed to reach the target
    heartbeat_timeout_s: float = 15.0         # wall
    land_timeout_s: float = 120.0             # vehicle time
    source_system: int = 245
    source_component: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    gps: bool = True                          # ArduPilot GUIDED (True) or GUIDED_NOGPS
    airframe: Airframe | None = None
    gains: Gains | None = None
    quiet: bool = False
    # reliability (issue 5, docs/reliability.md)
    signing_key: bytes | None = None          # MAVLink 2 signing: sign everything we send; never logged
    signing_link_id: int = 0
    require_signing: bool = False             # refuse unsigned input (needs signing_key); badly signed: always
    signing_timestamp_file: str | None = None # persisted signing timestamp (quadlink.link.signing.SigningState)
    resume: bool = False                      # take over a vehicle that is already flying (controller restart)
    max_rtt_s: float = 0.15                   # link guard round-trip limit (linkguard.py); 0 = off
    # control clock and inner-loop compensation (issue 14 items 3-4; offboard/compensate.py)
    clock: str = "auto"                       # auto | frames (one tick per lockstep frame) | wall (fixed rate)
    telemetry_hz: float | None = None         # ATTITUDE/LOCAL_POSITION_NED rate to ask for (None = rate_hz)
    estimator_latency_s: float = 0.0          # the vehicle's estimate is this much older than its stamp [s] (loop.py)
    estimator_latency_auto: bool = False      # identify that delay in flight, from estimator_latency_s (delayest.py)
    min_tick_ratio: float = 0.5               # tick-rate watchdog: land below this share of rate_hz (0 = off)
    inner_model: str = "auto"                 # auto: model the autopilot's inner loop from its parameters; off
    xy_predictor: float = 0.0                 # > 0: x/y feedback on the state predicted over the inner-loop lag,
                                              # the x/y gains x this (offboard/lagpredict.py); 0 = off
    hover_estimate: bool = True               # estimate the thrust scale in flight (wrong hover throttle)
    rt_priority: int = 0                      # SCHED_FIFO priority of the wall-clocked loop (0 = normal)
    # freezes of quadlink (issue 14; offboard/freeze.py): the setpoints may be held this long [s] by the
    # autopilot and still stop within freeze_margin_m of the target; None = 0.6 with attitude/rates, 0 = off
    freeze_hold_s: float | None = None
    freeze_margin_m: float = 0.5
    freeze_measured_stop: bool = False        # attitude: the x/y hold judged on the measured state (measuredstop.py)
    freeze_speed_bound: bool = False          # rates: a held braking rate bounded by the speed it takes off (heldspeed.py)
    freeze_climb_brake_cap: bool = True       # a climb's braking beyond the plan's cut to what a freeze may hold (heldbrake.py)
    freeze_climb_profile: bool | None = None  # a climb's approach a freeze can hold (climbhold.py; not through RotorPy's
                                              # inversion); None: the output's default -- on (attitude: the climb
                                              # brake cap's floor behind the thrust map, climbtrust.py)
    # paths (issue 13; quadlink.paths: NED relative to the start). Waypoints replace `target`; a trajectory is
    # flown after them (or alone)
    waypoints: tuple = ()                     # quadlink.paths.Waypoint, flown in order
    trajectory: object | None = None          # quadlink.paths.Circle / Figure8 (sample(t) -> PathSample)
    trajectory_label: str = ""
    mission: str | None = None                # "vehicle": download the autopilot's mission and fly its waypoints


@dataclass
class FlightResult:
    code: int
    reason: str
    vehicle: detect.Vehicle | None
    log: object                 # numpy array (n, NCOL)
    t_step_s: float | None      # vehicle time of the step start
    start_xyz: tuple | None     # paper frame
    target_xyz: tuple | None    # absolute paper-frame target
    transitions: list           # (vehicle t [s], from, to, why, wall monotonic [s])
    stats: dict
    legs: list = field(default_factory=list)   # per-leg metrics (Flight.fly_to / follow), in flight order

    def wall_between(self, a: str, b: str):
        """Wall seconds from entering phase a to entering phase b (None if either is missing)."""
        ta = next((w for _, _, to, _, w in self.transitions if to == a), None)
        tb = next((w for _, _, to, _, w in self.transitions if to == b), None)
        return None if ta is None or tb is None else tb - ta

    def vehicle_between(self, a: str, b: str):
        ta = next((t for t, _, to, _, _ in self.transitions if to == a), None)
        tb = next((t for t, _, to, _, _ in self.transitions if to == b), None)
        return None if ta is None or tb is None else tb - ta

