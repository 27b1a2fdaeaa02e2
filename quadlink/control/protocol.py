"""The controller seam: what every position controller (the paper's SMC, its robust variants, the PID
baseline) implements, and the small typed union of commands it can return.

    ctl = make_controller("smc", airframe, gains, rate_hz=250.0, output="wrench")
    ctl.reset(state, reference)
    cmd = ctl.update(state, reference, t_s)     # -> BodyWrench | ThrustAttitude | ThrustRates
    log_row = ctl.internals()                   # {name_with_unit: float} for logs and plots
    ctl.internals_names, ctl.internals_values() # the same as a fixed name tuple + a value tuple (hot loops)

Everything here is in the paper frame (world NWU z up, body FLU): the offboard side converts a command to
MAVLink at the one frame boundary (quadlink.core.frames). `output` says which stage of the cascade the
controller stops at -- the full wrench (the paper's U1..U4, for actuator output), thrust + attitude, or
thrust + body rates -- and so which Command type update() returns.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

from quadlink.core.state import Frame, Vec3, VehicleState

Output = Literal["wrench", "attitude", "rates"]
OUTPUT_STAGES: tuple[Output, ...] = ("wrench", "attitude", "rates")


@dataclass(frozen=True, slots=True)
class Reference:
    """Where the vehicle should be, paper frame. Derivatives are the reference's own (feed-forward); zero for a
    set point. A step is shaped inside the controller unless `shaped` is False (a trajectory that already
    carries feasible derivatives)."""
    position_m: Vec3
    velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    acceleration_m_s2: Vec3 = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    shaped: bool = True


@dataclass(frozen=True)
class BodyWrench:
    """The paper's U1..U4: collective thrust along body z (up) and body torques about FLU x, y, z.
    In the "mavlink" frame (quadlink.core.frames.to_mavlink) the torques are about FRD axes; the thrust is the
    same collective (along -z FRD)."""
    thrust_N: float
    torque_N_m: Vec3
    frame: Frame = "paper"


@dataclass(frozen=True, slots=True)
class ThrustAttitude:
    """Collective thrust and a ZYX Euler attitude target (paper frame), plus the body-rate feed-forward."""
    thrust_N: float
    attitude_rad: Vec3
    rates_ff_rad_s: Vec3 = (0.0, 0.0, 0.0)
    frame: Frame = "paper"


@dataclass(frozen=True, slots=True)
class ThrustRates:
    """Collective thrust and body-rate targets (FLU; FRD in the "mavlink" frame)."""
    thrust_N: float
    rates_rad_s: Vec3
    frame: Frame = "paper"


_new = object.__new__


def wrench(thrust_N, torque_N_m) -> BodyWrench:
    """BodyWrench(thrust_N, torque_N_m) in the paper frame, built without the generated __init__ (a controller's
    hot path: one per tick; same instance, 2x cheaper)."""
    w = _new(BodyWrench)
    w.__dict__.update(thrust_N=thrust_N, torque_N_m=torque_N_m, frame="paper")
    return w


Command = BodyWrench | ThrustAttitude | ThrustRates
COMMAND_OF_OUTPUT = {"wrench": BodyWrench, "attitude": ThrustAttitude, "rates": ThrustRates}


@runtime_checkable
class Controller(Protocol):
    """A position controller. `output` is fixed at construction; update() returns that stage's Command."""
    name: str
    output: Output
    rate_hz: float
    internals_names: tuple[str, ...]

    def reset(self, state: VehicleState, reference: Reference) -> None:
        """Start from `state` (filters and shapers at rest there) heading for `reference`."""

    def update(self, state: VehicleState, reference: Reference, t_s: float) -> Command:
        """One control tick at time t_s [s] (the controller's own clock; 1/rate_hz apart)."""

    def internals(self) -> dict[str, float]:
        """The last tick's internal signals (sliding variables, errors, references), names with units."""

    def internals_values(self) -> tuple:
        """internals() as a tuple in the order of internals_names (what the recorders store every tick)."""
