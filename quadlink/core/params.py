"""Airframe and gain parameters: explicit, validated, with the unit in every name.

One dataclass per file kind (reading and validating the files: core/paramfile.py). The TOML key of a field is the
field name itself (no copied field lists),
so a bad file is reported by the exact key the user wrote, e.g.

    quadlink: airframe file 'x.toml': mass_kg must be a finite number > 0, got -1.0
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from quadlink.core.paramfile import (  # noqa: F401  (ParamError, from_mapping, to_mapping: the public API here)
    RANGE_NOTE,
    ParamError,
    _from_toml,
    _validate,
    from_mapping,
    to_mapping,
)


def _positive(name, v):
    return None if v > 0 else f"{name} must be a finite number > 0, got {v!r}"


def _non_negative(name, v):
    return None if v >= 0 else f"{name} must be a finite number >= 0, got {v!r}"


def _unit_interval(open_hi: bool = False, unit: str = ""):
    """The check of a value in [0, 1] ([0, 1) with open_hi), its unit (e.g. " s") in the message."""
    def check(name, v):
        ok = 0 <= v < 1 if open_hi else 0 <= v <= 1
        return None if ok else f"{name} must be in [0, 1{')' if open_hi else ']'}{unit}, got {v!r}"
    return check


def _spec(section: str, check=_positive, kind=float, default=dataclasses.MISSING, lo=None, hi=None):
    """A numeric field: `check` (sign, open intervals) first, then the physical range: a value > 0 must be >= lo
    (fields where 0 means off keep 0), every value <= hi. See RANGE_NOTE."""
    return field(default=default, metadata={"section": section, "check": check, "kind": kind, "lo": lo, "hi": hi})


# The ranges are what a real multirotor can have, from a 27-30 g Crazyflie (0.03 kg; Ixx 1.4e-5 kg m^2;
# b 2.3e-8 N/(rad/s)^2, d 7.8e-10 N m/(rad/s)^2; 2,500 rad/s; arm 0.046 m) to a 25 kg octocopter (1-2 kg m^2,
# 0.7 m arms, ~1e-3 N/(rad/s)^2 propellers at ~400 rad/s), each widened by about an order of magnitude; the gains'
# by the same reasoning (a 10 g acceleration limit is no multirotor's, a 1e-300 boundary layer is a division by 0).
# They keep 1e308, 1e-300, 1e6 s out of the arithmetic (before: "bang-bang accelerations must be finite", no field
# named). docs/reliability.md §9.
MAX_THRUST_TO_WEIGHT = 50.0


@dataclass(frozen=True)
class Airframe:
    """Physical parameters of the paper's quadrotor model (paper frame: world z up, body FLU, '+' layout)."""

    mass_kg: float = _spec("airframe", lo=0.005, hi=250.0)                          # m
    arm_length_m: float = _spec("airframe", lo=0.01, hi=5.0)                        # l
    ixx_kg_m2: float = _spec("airframe", lo=1e-07, hi=100.0)                        # Ix
    iyy_kg_m2: float = _spec("airframe", lo=1e-07, hi=100.0)                        # Iy
    izz_kg_m2: float = _spec("airframe", lo=1e-07, hi=100.0)                        # Iz
    rotor_inertia_kg_m2: float = _spec("airframe", _non_negative, hi=0.1)           # Jr
    thrust_coeff_N_s2: float = _spec("airframe", lo=1e-10, hi=0.1)                  # b  [N/(rad/s)^2]
    drag_coeff_N_m_s2: float = _spec("airframe", lo=1e-13, hi=0.01)                 # d  [N m/(rad/s)^2]
    gravity_m_s2: float = _spec("airframe", lo=1.0, hi=30.0)                        # g
    omega_max_rad_s: float = _spec("airframe", lo=10.0, hi=10000.0)                 # rotor speed limit
    motor_tau_s: float = _spec("airframe", _non_negative, hi=1.0)                   # first-order motor lag, 0 = ideal
    linear_drag_N_s_m: float = _spec("airframe", _non_negative, hi=100.0)           # translational drag, 0 = paper
    name: str = field(default="unnamed", metadata={"section": "airframe", "kind": str})

    def __post_init__(self):
        _validate(self, "airframe")
        if self.omega_max_rad_s <= self.omega_hover_rad_s:
            raise ParamError(
                f"omega_max_rad_s must exceed the hover rotor speed {self.omega_hover_rad_s:.1f} rad/s "
                f"(sqrt(m g / 4 b)), got {self.omega_max_rad_s!r}")
        if self.thrust_to_weight > MAX_THRUST_TO_WEIGHT:
            raise ParamError(
                f"airframe thrust-to-weight 4 b w_max^2 / (m g) must be <= {MAX_THRUST_TO_WEIGHT:g} (racing quadrotors "
                f"reach ~15), got {self.thrust_to_weight:.4g} from thrust_coeff_N_s2 {self.thrust_coeff_N_s2!r}, "
                f"omega_max_rad_s {self.omega_max_rad_s!r}, mass_kg {self.mass_kg!r}")

    # --- derived quantities (never stored, so they can't drift from the inputs) ---
    @property
    def weight_N(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def omega_hover_rad_s(self) -> float:
        return math.sqrt(self.weight_N / (4.0 * self.thrust_coeff_N_s2))

    @property
    def thrust_max_N(self) -> float:
        """Collective thrust with every rotor at omega_max: 4 b w_max^2 (eq 19)."""
        return 4.0 * self.thrust_coeff_N_s2 * self.omega_max_rad_s ** 2

    @property
    def thrust_to_weight(self) -> float:
        return self.thrust_max_N / self.weight_N

    @property
    def hover_throttle(self) -> float:
        """Normalized thrust at hover if thrust is linear in the command (PX4 MPC_THR_HOVER analogue)."""
        return self.weight_N / self.thrust_max_N

    @property
    def torque_max_roll_N_m(self) -> float:
        """Roll/pitch torque with one rotor at w_max and its opposite at 0: b l w_max^2 (eq 20)."""
        return self.thrust_coeff_N_s2 * self.arm_length_m * self.omega_max_rad_s ** 2

    @property
    def torque_max_yaw_N_m(self) -> float:
        """Yaw torque with one diagonal pair at w_max, the other at 0: 2 d w_max^2 (eq 20)."""
        return 2.0 * self.drag_coeff_N_m_s2 * self.omega_max_rad_s ** 2


# the sliding laws (quadlink.control.laws.LAW_NAMES; a test checks the two agree)
LAW_CHOICES = ("paper", "integral", "st", "eso", "integral-eso", "st-eso")


@dataclass(frozen=True)
class Gains:
    """Controller gains (paper Sec. IV where given). See gains/paper.toml for the meaning of each."""

    alpha_roll_1_s: float = _spec("attitude", lo=0.001, hi=1000.0)                  # alpha1
    alpha_pitch_1_s: float = _spec("attitude", lo=0.001, hi=1000.0)                 # alpha2
    alpha_yaw_1_s: float = _spec("attitude", lo=0.001, hi=1000.0)                   # alpha3
    k_switch_roll_rad_s2: float = _spec("attitude", _non_negative, hi=10000.0)      # k1
    k_linear_roll_1_s: float = _spec("attitude", _non_negative, hi=1000.0)          # k2
    k_switch_pitch_rad_s2: float = _spec("attitude", _non_negative, hi=10000.0)     # k3
    k_linear_pitch_1_s: float = _spec("attitude", _non_negative, hi=1000.0)         # k4
    k_switch_yaw_rad_s2: float = _spec("attitude", _non_negative, hi=10000.0)       # k5
    k_linear_yaw_1_s: float = _spec("attitude", _non_negative, hi=1000.0)           # k6
    alpha_z_1_s: float = _spec("altitude", lo=0.001, hi=1000.0)                     # alpha7
    k_switch_z_m_s2: float = _spec("altitude", _non_negative, hi=100.0)             # k7
    k_linear_z_1_s: float = _spec("altitude", _non_negative, hi=1000.0)             # k8
    alpha_xy_1_s: float = _spec("position", lo=0.001, hi=1000.0)
    k_switch_xy_m_s2: float = _spec("position", _non_negative, hi=100.0)
    k_linear_xy_1_s: float = _spec("position", _non_negative, hi=1000.0)
    tilt_max_deg: float = _spec("position", lambda n, v: None if 0 < v < 90 else
                                f"{n} must be in (0, 90) degrees (eq 41 is singular at 90, errata E22), got {v!r}")
    speed_max_xy_m_s: float = _spec("reference", lo=0.01, hi=100.0)
    accel_max_xy_m_s2: float = _spec("reference", lo=0.01, hi=100.0)
    speed_max_z_m_s: float = _spec("reference", lo=0.01, hi=100.0)
    accel_max_z_m_s2: float = _spec("reference", lo=0.01, hi=100.0)
    attitude_filter_wn_rad_s: float = _spec("reference", lo=0.1, hi=10000.0)
    attitude_filter_zeta: float = _spec("reference", lo=0.01, hi=100.0)
    boundary_layer: float = _spec("switching", lo=1e-06, hi=1000.0)
    function: str = field(default="sign", metadata={"section": "switching", "kind": str,
                                                     "choices": ("sign", "sat", "tanh")})
    # reference envelope [ours] (docs/control.md, "Reference"); the defaults are the values these had as
    # module constants, so a gains file without them behaves exactly as before
    envelope_fraction: float = _spec("reference", lambda n, v: None if 0 < v <= 1 else
                                     f"{n} must be in (0, 1], got {v!r}", default=0.8)
    accel_max_z_down_m_s2: float = _spec("reference", lambda n, v: None if v >= 0 else
                                         f"{n} must be >= 0 (0 = same as accel_max_z_m_s2), got {v!r}",
                                         default=0.0, hi=100.0)
    jerk_filter_s: float = _spec("reference", _non_negative, default=0.3, hi=10.0)
    # the vertical reference's upward deceleration when it brakes a *descent* [m/s^2] (reference.StepShaper): the
    # descent's braking then leaves the thrust circle room for the x/y reference and the feedback; 0 = the up
    # limit accel_max_z_m_s2 (as before)
    accel_max_z_brake_descent_m_s2: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # ... with an observer law, at most this share of the estimated up margin kappa_hat f_max - g [share] (floor 0.5):
    # an omega_max error is unseen until the rotors clip, so a descent's braking keeps room for it; 0 = off
    brake_descent_margin_fraction: float = _spec("reference", _unit_interval(), default=0.0)
    # the vertical reference's downward deceleration when it brakes a *climb* [m/s^2] (reference.StepShaper): a climb may
    # brake harder than a descent starts (the start of a descent is where x/y steps lose their tilt room); 0 = the down
    # limit accel_max_z_down_m_s2 for both (as before)
    accel_max_z_brake_climb_m_s2: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # ... with an observer law, as this share of the estimated up margin kappa_hat f_max - g [share] (never below
    # accel_max_z_down_m_s2, never above accel_max_z_brake_climb_m_s2; held while a climb brakes): a vehicle with thrust
    # to spare brakes its climb harder, a weak one keeps the down limit; 0 = off (the fixed value)
    brake_climb_margin_fraction: float = _spec("reference", _unit_interval(), default=0.0)
    # ... and at most g - this x kappa_hat f_max [share of the estimated full thrust] (with the share above): the braking's
    # collective keeps that share of the vehicle's thrust, i.e. torque room for the tilt x/y needs meanwhile (a light,
    # strong vehicle braking at g - a_bc has a small collective against its f_max); 0 = off
    brake_climb_collective_fraction: float = _spec("reference", _unit_interval(open_hi=True), default=0.0)
    # the feedback reserve [ours] (docs/control.md 11.3): with an observer law the vertical reference may accelerate up
    # at most kappa_hat f_max - g - reserve_z_m_s2 (kappa_hat: the estimated thrust scale), and the x/y tilt budget
    # loses reserve_disturbance_fraction x |estimated horizontal disturbance|; no observer: the defaults change nothing.
    reserve_z_m_s2: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # ... and keeps this share of the estimated up-acceleration margin kappa_hat f_max - g (a heavy vehicle's
    # margin is small: a share costs it less than a fixed m/s^2)
    reserve_z_fraction: float = _spec("reference", _unit_interval(open_hi=True), default=0.0)
    reserve_disturbance_fraction: float = _spec("reference", _non_negative, default=1.0, hi=100.0)
    # z lag priority [1/s]: with an observer the x/y reference's tilt budget is the envelope left at the vertical
    # specific force g + a_z,ref - k s8 (s8 < 0: the vehicle behind its climb), i.e. the z feedback's catch-up
    # comes before new x/y acceleration (never below the x/y braking plan); 0 = off
    z_lag_priority_1_s: float = _spec("reference", _non_negative, default=0.0, hi=1000.0)
    # ... acting only on the lag beyond this [m/s] (budget.lag_s8: min(s8 + this, 0)); 0 = off (s8 itself)
    z_lag_priority_deadband_m_s: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # the climb's braking floor [m/s^2] (with brake_climb_margin_fraction; budget.brake_climb_share, docs/control.md
    # 11.7): the margin share is raised to at least this (then capped by accel_max_z_brake_climb_m_s2 and the collective
    # bound), so a vehicle with a small margin brakes its climb harder instead of at accel_max_z_down_m_s2; 0 = off
    brake_climb_floor_m_s2: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # a climb the vehicle lags from its start [m/s^2], [m/s], [share] (budget.climb_lag_brake, docs/control.md 11.12):
    # with an observer, a vehicle whose s8 falls below -climb_lag_latch_m_s in a climb's first 0.3 s brakes it at this,
    # and its x/y plan counts on climb_lag_xy_share of that extra braking; 0 = off
    climb_lag_brake_m_s2: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    climb_lag_latch_m_s: float = _spec("reference", _non_negative, default=0.5, hi=100.0)
    climb_lag_xy_share: float = _spec("reference", _unit_interval(), default=0.0)
    # ... and aims its vertical plan this share of the climb above the target until the plan nears it (control/
    # climbaim.py, docs/control.md 11.19); 0 = off
    climb_lag_aim_fraction: float = _spec("reference", _non_negative, default=0.0, hi=0.5)
    # the wind's push at rest along the x/y braking, learned in flight [s] (control/windpush.py, docs/control.md 11.17):
    # with an observer, d_hat is regressed on the vehicle's velocity over this window (the drag's slope, not known to the
    # model) and the x/y braking curve counts on its deceleration less the tailwind's push at rest; 0 = off
    wind_push_window_s: float = _spec("reference", _non_negative, default=0.0, hi=1000.0)
    # the vertical plan governor [m], [m/s] (zgovern.govern, docs/control.md 11.7): the moving plan leads by <= these; 0 = off
    z_plan_lead_max_m: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    z_plan_lead_max_m_s: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # x/y braking plan while the vertical reference brakes [share]: with an observer the x/y braking curve counts on
    # the tilt room of z's braking until z stops, then on this share of the extra room at hover (0 = the worst case)
    xy_brake_after_z_fraction: float = _spec("reference", _unit_interval(), default=0.0)
    # coupled z-x/y plan [m/s^2] (docs/control.md 11.3): with an observer the climb is capped on the thrust circle so x/y
    # keeps this acceleration while z accelerates up (the lag priority and the braking plan count on it); 0 = off
    coupled_xy_accel_m_s2: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # the x/y braking plan's vertical stop time from the vehicle too [share] (docs/control.md 11.3): with the after-z
    # plan, t_z = max(the reference's, this x the vehicle's own time to rest at z's braking); 0 = off
    xy_brake_vehicle_z_factor: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # hold the x/y braking plan [0 or 1] (budget.hold_brake_plan, docs/control.md 11.3): with an observer, 1 = while
    # the vertical reference moves, the x/y braking deceleration is the largest of this move so far; 0 = off
    xy_brake_plan_hold: float = _spec("reference", lambda n, v: None if v in (0, 1) else
                                      f"{n} must be 0 (off) or 1 (on), got {v!r}", default=0.0)
    # 1 = the after-z plan's t_z is the vertical plan's own braking curve's (control/jointplan.py, 11.13); 0 = off
    xy_joint_schedule: float = _spec("reference", lambda n, v: None if v in (0, 1) else
                                     f"{n} must be 0 (off) or 1 (on), got {v!r}", default=0.0)
    # slope of the vertical reference's final linear braking region [1/s] (reference.StepShaper, docs/control.md 4):
    # the sqrt braking curve hands over to v = k e within a/k^2 of the target; 0 = the shapers' common 6/s
    # (reference.SHAPER_GAIN_1_S). Capped at 0.25/tau (12.5/s at 250 Hz) by the shaper
    shaper_gain_z_1_s: float = _spec("reference", _non_negative, default=0.0, hi=1000.0)
    # ... and of the x/y reference [1/s] but not in a descent (control/jointplan.py, docs/control.md 11.13); 0 = 6/s
    shaper_gain_xy_1_s: float = _spec("reference", _non_negative, default=0.0, hi=1000.0)
    # the feedback's reserve in the x/y reference's envelope [ours] (quadlink/control/budget.py, docs/control.md 11.3):
    # in every phase of the vertical plan (and at rest: horizontal-only steps) the x/y reference's acceleration budget
    # is the envelope at the vertical plan's specific force f_z with the tilt limit lowered by reserve_tilt_deg and the
    # thrust circle's radius by reserve_thrust_m_s2 (then x envelope_fraction); the vehicle's own limits are not
    # changed, so the feedback keeps that tilt and that thrust. 0, 0 = the envelope as before
    reserve_tilt_deg: float = _spec("reference", _non_negative, default=0.0, hi=90.0)
    reserve_thrust_m_s2: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # x/y feedback on the lagged reference [s]: the x/y errors compare the vehicle with the shaped reference's (r, v) of
    # this long ago while the feedforward acceleration is this tick's, so the lag of the tilt behind the position loop's
    # command (the attitude command filter, ~2 zeta / wn, and the attitude loop) is not an error the feedback fights
    # (it drove the catch-up overshoot of short steps); 0 = off (the errors against this tick's reference)
    xy_feedback_delay_s: float = _spec("reference", _unit_interval(unit=" s"), default=0.0)
    # the tilt's vertical lead [s] (quadlink/control/budget.py): the thrust direction is computed with the vertical
    # reference's acceleration this far ahead while it falls (a climb that starts to brake), so the lagging tilt meets
    # the thrust of then (~ the x/y feedback delay); needs jerk_filter_s > 0 (its un-smoothed acceleration leads by half
    # the window); inactive while the vehicle lags its vertical reference; 0 = off
    tilt_z_lead_s: float = _spec("reference", _unit_interval(unit=" s"), default=0.0)
    # the attitude command filter's lag compensated for the feedforward [s] (quadlink/control/feedforward.py: + this x
    # the rate of the references' feedforward tilt, faded in from 0.8 g to g of the vertical reference); 0 = off
    attitude_lead_s: float = _spec("reference", _unit_interval(unit=" s"), default=0.0)
    # the vertical / horizontal plan pre-rolled this long at a start [s] (control/preview.py; the jerk filter's T/2); 0 = off
    preview_z_s: float = _spec("reference", _unit_interval(unit=" s"), default=0.0)
    preview_xy_s: float = _spec("reference", _unit_interval(unit=" s"), default=0.0)
    # hold the tilt at low collective [share of g] (control/tilthold.py): while the z law asks below this x g the
    # attitude command keeps last tick's roll and pitch (issue 10's kind C, docs/control.md 11.9); 0 = off
    tilt_hold_thrust_fraction: float = _spec("reference", _unit_interval(open_hi=True), default=0.0)
    # observer laws: the z law leaves the x/y feedback's braking up to this [m/s^2] (control/xyshare.py, 11.15); 0 = off
    xy_feedback_share_m_s2: float = _spec("reference", _non_negative, default=0.0, hi=100.0)
    # share of the model's full thrust 4 b w_max^2 the controller may ask for (the thrust reserve of the mixer:
    # a rotor whose real w_max is lower than the model's keeps a torque differential); 1 = all of it
    thrust_ceiling_fraction: float = _spec("reference", lambda n, v: None if 0 < v <= 1 else
                                           f"{n} must be in (0, 1], got {v!r}", default=1.0)
    # attitude priority by feedback: the collective ceiling drops by this share of the full thrust per rad/s of
    # attitude sliding variable (max |s2|, |s4|), so rotors clipped by a real w_max below the model's come back
    # under it and the torque differential returns; 0 = off
    ceiling_attitude_gain_s_rad: float = _spec("reference", _non_negative, default=0.0, hi=1000.0)
    # ... and comes back up at most this fast [share of the full thrust per s] (fast attack, slow release: the
    # ceiling remembers a real w_max found below the model's instead of clipping the rotors again)
    ceiling_recovery_1_s: float = _spec("reference", default=1.0, lo=0.0001, hi=10000.0)
    # the sliding law and its parameters (quadlink/control/laws.py, observer.py; docs/control.md "Robust laws").
    # Defaults: the paper's law, so a gains file without [law] flies exactly as before.
    law: str = field(default="paper", metadata={"section": "law", "kind": str, "choices": LAW_CHOICES})
    k_integral_att_1_s: float = _spec("law", default=2.0, lo=0.0001, hi=1000.0)     # conditional integrator rate k_i
    k_integral_z_1_s: float = _spec("law", default=2.0, lo=0.0001, hi=1000.0)
    k_integral_xy_1_s: float = _spec("law", default=1.0, lo=0.0001, hi=1000.0)
    k_twist_att_rad_s3: float = _spec("law", _non_negative, default=20.0, hi=100000.0)  # super-twisting integral gain
    k_twist_z_m_s3: float = _spec("law", _non_negative, default=10.0, hi=10000.0)
    k_twist_xy_m_s3: float = _spec("law", _non_negative, default=5.0, hi=10000.0)
    disturbance_max_att_rad_s2: float = _spec("law", _non_negative, default=50.0, hi=10000.0)  # clamp of w and d_hat
    disturbance_max_z_m_s2: float = _spec("law", _non_negative, default=5.0, hi=1000.0)
    disturbance_max_xy_m_s2: float = _spec("law", _non_negative, default=4.0, hi=1000.0)
    observer_att_rad_s: float = _spec("law", _non_negative, default=0.0, hi=10000.0)  # ESO double pole; 0 = off
    observer_z_rad_s: float = _spec("law", _non_negative, default=10.0, hi=10000.0)
    # the thrust scale kappa_hat learns only while the vertical thrust believed applied is >= this x g (observer.py:
    # near U1 = 0 the rotors give what the torques or the idle hold, not U1, and kappa is not identifiable); 0 = off
    observer_kappa_min_thrust_fraction: float = _spec("law", _unit_interval(open_hi=True), default=0.0)
    # the vehicle's rotor ceiling learned from kappa_hat's drop while a rotor is at the ceiling the mixer believes,
    # floored at this share of omega_max; the wrench is mixed there (control/rotorceiling.py, docs/control.md 11.20); 0 = off
    rotor_ceiling_floor_fraction: float = _spec("law", _unit_interval(open_hi=True), default=0.0)
    observer_xy_rad_s: float = _spec("law", _non_negative, default=5.0, hi=10000.0)

    def __post_init__(self):
        _validate(self, "gains")
        if self.reserve_tilt_deg >= self.tilt_max_deg:
            raise ParamError(f"gains field reserve_tilt_deg must be < tilt_max_deg ({self.tilt_max_deg!r}: the x/y "
                             f"reference needs some tilt), got {self.reserve_tilt_deg!r}")

    def replace(self, **changes) -> "Gains":
        return dataclasses.replace(self, **changes)


def load_airframe(path: str | Path | None = None) -> Airframe:
    """Load an airframe TOML file (default: the bundled OS4)."""
    return _from_toml(Airframe, path, "os4.toml", "airframes", "airframe")


BUNDLED_GAINS = ("paper", "tuned", "robust", "robust_inner")    # quadlink/gains/NAME.toml, selectable by name


def load_gains(path: str | Path | None = None) -> Gains:
    """Load a gains TOML file (default: the paper's gains plus our documented choices).

    A bundled set is selected by name (`paper`, `tuned`, `robust`) unless a file of that name exists."""
    if isinstance(path, str) and path in BUNDLED_GAINS and not Path(path).exists():
        return _from_toml(Gains, None, f"{path}.toml", "gains", "gains")
    try:
        return _from_toml(Gains, path, "paper.toml", "gains", "gains")
    except ParamError as e:
        if path is not None and "cannot read" in str(e):
            raise ParamError(f"{e}; bundled gains by name: {', '.join(BUNDLED_GAINS)}") from None
        raise
