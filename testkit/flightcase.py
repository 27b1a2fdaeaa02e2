"""A case of the flight matrix and its outcome (testkit/flightmatrix.py flies it, testkit/flightjudge.py judges it):
the step syntax 'N,E,D[@YAW][^H]' (NED metres, yaw clockwise from North, H m up before the step), the vehicle, the
output and the condition."""
from __future__ import annotations

from dataclasses import dataclass, field

STEPS_NED = {"10,-10,-10": ((10.0, -10.0, -10.0), None), "3,-2,-4": ((3.0, -2.0, -4.0), None),
             "0,0,-5": ((0.0, 0.0, -5.0), None), "2,0,-2@90": ((2.0, 0.0, -2.0), 90.0)}
MOVING_M = 0.5
FREEZES = ("stall:", "vfreeze:")     # real-time SIGSTOP of quadlink; a freeze in vehicle time (testkit/vfreeze.py)


def is_freeze(condition: str) -> bool:
    """A condition that freezes quadlink mid-step (judged on the path, not on overshoot and settling)."""
    return condition.startswith(FREEZES)


def is_lockstep(condition: str) -> bool:
    """A condition flown against a lockstep vehicle (vehicle time: reproducible, independent of the load)."""
    return condition == "nominal" or condition.startswith("vfreeze:")


def start_height(text: str) -> float:
    """'STEP^H': the step starts H m above the take-off point (a descent when D > 0); 0 without ^."""
    _, _, h = text.partition("^")
    return float(h) if h else 0.0


def parse_step(text: str):
    """'N,E,D' or 'N,E,D@YAWDEG' (NED, yaw clockwise from North) -> ((n, e, d), yaw_deg | None); a '^H' suffix
    (the step starts H m up: fly climbs there first, then flies the step; see start_height) is ignored here."""
    text = text.partition("^")[0]
    if text in STEPS_NED:
        return STEPS_NED[text]
    pos, _, yaw = text.partition("@")
    v = tuple(float(a) for a in pos.split(","))
    if len(v) != 3:
        raise ValueError(f"step {text!r}: expected N,E,D[@YAW]")
    return v, (float(yaw) if yaw else None)


@dataclass
class Case:
    autopilot: str
    output: str
    step: str
    condition: str = "nominal"
    vehicle_args: tuple = ()
    fly_args: tuple = ()

    @property
    def name(self) -> str:
        return f"{self.autopilot}/{self.output}/{self.step}/{self.condition}"


@dataclass
class Outcome:
    case: Case
    rc: int | None
    metrics: dict = field(default_factory=dict)
    offline: dict = field(default_factory=dict)
    offline_own: dict = field(default_factory=dict)   # the same step offline with the gains the flight flew
    path_dev_m: float | None = None            # stalls: from the undisturbed flight's path
    path_dev_offline_m: float | None = None    # stalls: from the offline trajectory
    wall_s: float = 0.0
    failures: list = field(default_factory=list)
    log_tail: str = ""

    @property
    def ok(self) -> bool:
        return not self.failures
