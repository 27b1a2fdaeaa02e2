"""What `quadlink fly` learns about the vehicle it actually flies when that vehicle is not the airframe it was given
(issue 14 item 4 on other vehicles; docs/history/flying-real-vehicles-sessions.md 11.11).

quadlink's controller is built on an airframe (the bundled OS4 unless `--airframe`): its mass, rotors and inertia.
A real vehicle is another one. What the position loop needs of it, and where it comes from:

* **The thrust curve and its top** (`thrust_curve`). The hover point the autopilot reports
  (MPC_THR_HOVER / MOT_THST_HOVER) fixes one point of the setpoint -> force curve; the curve through the autopilot's
  output stage (thrustmap.py) has one unknown more, the motors' curvature k (thrust = T_max ((1 - k) c + k c^2) for
  ESC command c) *or* the thrust-to-weight T_max / W: one number cannot give both. thrustmap.force_curve assumes the
  airframe's T_max / W and fits k to the hover point. That is exact on the airframe and impossible on another
  vehicle whenever the fitted k leaves [0, 1] (no motor of the family gives the reported hover point with the
  airframe's thrust-to-weight): the OS4's rotors on a 0.85 kg vehicle report MPC_THR_HOVER 0.65 through
  THR_MDL_FAC 0.5 (k fits 1.30) and MOT_THST_HOVER 0.62 through MOT_THST_EXPO 0.65 (1.31). Then the vehicle is
  not the airframe, and the motor curve the autopilot itself is configured with -- PX4's THR_MDL_FAC, ArduPilot's
  MOT_THST_EXPO over MOT_SPIN_MIN..MAX, the parameters that exist to describe the motors -- is taken instead, and
  T_max / W follows from the hover point. Measured on that vehicle: PX4 top 11.5 N (the fit, clipped) -> 9.80 N
  (true 9.80 N, in the controller's force units), ArduPilot 10.4 -> 9.42 N (true 9.08 N).
  The curve sets the thrust setpoint for every U1 (ThrustMap); the controller keeps planning with the airframe's
  top (its f_max): planning with the vehicle's own, lower top was tried and not kept -- x/y settled 1.35 -> 1.49 x
  (PX4 attitude (10, -10, -10)) and 1.34 -> 1.63 x ((3, -2, -4)) slower, because the reference's x/y budget is the
  thrust circle above the vertical force, and a smaller circle shrinks it in every phase, while a top promised too
  high is only clipped at setpoint 1 during the climb (docs/history/flying-real-vehicles-sessions.md 11.11).

* **The motors' lag** (`thrust_lag_s`, `z_switch_for_lag`). No autopilot reports it; a simulated vehicle does
  (sim_vehicle's SIM_MOT_TAU / SIM_MOT_TC, PX4 SIH's SIH_T_TAU), else the airframe's. The z loop's boundary-layer
  slope is kept within what that lag allows (its hold limit-cycled on RotorPy's crazyflie, 72 ms motors).

Everything here is a pure function of the reported parameters and the airframe; compensate.configure
calls it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from quadlink.offboard import inner, thrustmap

__all__ = ["ThrustModel", "thrust_curve", "fit_motor_factor", "thrust_lag_s", "z_switch_for_lag"]


@dataclass(frozen=True)
class ThrustModel:
    """The setpoint -> force curve [N, the controller's force units] and where it came from."""
    force: Callable[[float], float]
    motor_factor: float           # k of the motors' thrust = T_max ((1 - k) c + k c^2)
    thrust_max_N: float           # force at setpoint 1
    source: str                   # "airframe" (its thrust-to-weight, k fitted) | "autopilot motor model"


def fit_motor_factor(command_hover: float, weight_fraction: float) -> float:
    """The unclipped k with (1 - k) c + k c^2 = weight_fraction at the hover command c (inf when c is 0 or 1)."""
    c = command_hover
    if not 0.0 < c < 1.0:
        return float("inf")
    return (c - weight_fraction) / (c - c * c)


def _own_motor_factor(chain: thrustmap.OutputChain) -> float:
    """The motor curvature the autopilot's own output stage is configured for (THR_MDL_FAC, MOT_THST_EXPO)."""
    k = chain.thr_mdl_fac if chain.kind == "px4" else chain.expo if chain.kind == "ardupilot" else 0.0
    return 0.0 if k < 0.0 else 1.0 if k > 1.0 else k


def thrust_curve(kind: str, values: dict, hover_u: float, weight_N: float, airframe_thrust_max_N: float) -> ThrustModel:
    """The ThrustModel of an autopilot output stage `kind` ("px4", "ardupilot"; else a line through the hover point)
    from the reported parameters (`values`), the reported hover setpoint hover_u, the controller's weight and the
    airframe's thrust at full command (module docstring)."""
    if not (airframe_thrust_max_N > weight_N > 0.0) or not 0.0 < hover_u < 1.0:
        raise ValueError(f"need thrust_max > weight > 0 and 0 < hover < 1, got {airframe_thrust_max_N!r}, "
                         f"{weight_N!r}, {hover_u!r}")
    if kind not in ("px4", "ardupilot"):
        top = weight_N / hover_u
        return ThrustModel(lambda u: top * (0.0 if not u > 0.0 else 1.0 if u > 1.0 else u), 0.0, top, "hover line")
    chain = thrustmap.chain_from_params(kind, values)
    c_h = chain.command(hover_u)
    k_fit = fit_motor_factor(c_h, weight_N / airframe_thrust_max_N)
    if 0.0 <= k_fit <= 1.0:                          # the airframe's thrust-to-weight is possible: as before
        fitted, k = thrustmap.force_curve(chain, hover_u, weight_N, airframe_thrust_max_N)
        return ThrustModel(fitted, k, fitted(1.0), "airframe")
    k = _own_motor_factor(chain)
    rel_h = (1.0 - k) * c_h + k * c_h * c_h
    top = weight_N / rel_h if rel_h > 0.0 else airframe_thrust_max_N

    def force(u: float) -> float:
        c = chain.command(u)
        return top * ((1.0 - k) * c + k * c * c)
    return ThrustModel(force, k, force(1.0), "autopilot motor model")


THRUST_LAG_PARAMS = ("SIM_MOT_TAU", "SIH_T_TAU", "SIM_MOT_TC")   # a simulated vehicle's motor time constant [s]
Z_SLOPE_LAG_MAX = 2.0         # the z sliding variable's slope inside the boundary layer x the thrust lag at most this


def thrust_lag_s(values: dict, airframe) -> tuple[float, str]:
    """(the vehicle's motor time constant [s], where it came from). No autopilot reports its motors' lag; a simulated
    vehicle does: sim_vehicle's SIM_MOT_TAU (the airframe's motors: RotorPy's tau_m for --physics rotorpy, 72 ms on
    the crazyflie) or, when that is 0, SIM_MOT_TC (its plant motors behind an autopilot inner loop), PX4 SIH's
    SIH_T_TAU. Else the airframe's motor_tau_s (0: ideal motors)."""
    for name in THRUST_LAG_PARAMS:
        v = values.get(name)
        try:
            v = float(v) if v is not None else math.nan
        except (TypeError, ValueError):
            v = math.nan
        if math.isfinite(v) and 0.0 < v <= inner.TAU_MAX_S:
            return v, name
    return max(float(airframe.motor_tau_s), 0.0), "airframe"


def z_switch_for_lag(gains, tau_thrust_s: float) -> float | None:
    """A smaller k_switch_z [m/s^2] when the z loop's boundary-layer slope has too little phase for the thrust lag, else
    None. Inside the boundary layer the z sliding variable obeys s' = -K s with K = k_switch_z / boundary_layer +
    k_linear_z (smc.accel_command); through a first-order thrust lag tau that loop is a second-order one with damping
    1 / (2 sqrt(K tau)): robust_inner's K = 92 /s on RotorPy's crazyflie (72 ms motors) is 0.19 -- its z hold
    limit-cycled (thrust setpoint 0.18..0.67, z 3.3 x offline on a -96 deg turn). K tau <= Z_SLOPE_LAG_MAX keeps the
    damping >= 0.35; the OS4's 20 ms plant motors give K <= 100, above robust_inner's 92: unchanged there."""
    if gains.function == "sign" or not (isinstance(tau_thrust_s, (int, float)) and 0.0 < tau_thrust_s <= inner.TAU_MAX_S):
        return None
    k_max = Z_SLOPE_LAG_MAX / tau_thrust_s - gains.k_linear_z_1_s
    want = max(k_max, 0.0) * gains.boundary_layer
    return want if want < gains.k_switch_z_m_s2 else None
