"""How hard a climb may brake in a setpoint a freeze would hold (issue 14; offboard/freeze.py clamp_command).

A climb brakes by taking thrust away: the vertical acceleration sent is g - f < 0 (up positive). The freeze guard
bounds what a held setpoint carries the vehicle *past* its target; it never cut braking. But braking held for a
whole freeze reverses the climb: at the top of a 10 m climb the altitude loop, 0.07 m behind its reference and
0.27 m/s faster, asked U1 = 0.4 N (ArduPilot personality, real time, a 0.6 s stall at 0.75 of the step): the vehicle
stopped, fell, resumed 0.5 m below its target falling 2.4 m/s, and its recovery at full thrust (T/W 1.65) let it sag
to 1.33 m below (docs/flying-real-vehicles.md "What fails"). Holding the plan's own braking (5.6 m/s^2) from that
state ends within 0.5 m.

The model: a climb at v > 0 [m/s] toward a target d [m] above; a downward deceleration a [m/s^2] held for T [s]
(the hold plus the resume's detection); then the vehicle keeps the speed it has for the reaction lag L [s] and
brakes at b [m/s^2] (the recovery's upward envelope). Two things may leave it below the target:

* a stop short of it: the highest point is h = v^2 / (2 a) (if a T > v; else the hold ends still climbing and
  nothing falls);
* the fall back from that highest point, with u = a T - v the speed down at the resume:
  R(a) = u^2 / (2 a) + u L + u^2 / (2 b).

`held_climb_brake_max` is the largest a with max(d - h, 0) + R(a) <= margin (both terms grow with a, so
bisection). clamp_command never cuts the braking below the plan's own deceleration (a climb whose reference
brakes at its nominal curve is not slowed: a cap at the plan cost the nominal (3, -2, -4) step 1.20 -> 1.88 x
offline, session 16); only the feedback's braking beyond it, where a freeze would not leave it within the margin.
"""
from __future__ import annotations

import math


def climb_brake_fall_m(a_m_s2: float, d_m: float, v_m_s: float, hold_s: float, lag_s: float,
                       b_up_m_s2: float) -> float:
    """How far below its target [m] a climb at v [m/s], d [m] short of it, ends if a downward deceleration a
    [m/s^2] is held for hold_s, then its speed for lag_s, then it brakes at b_up [m/s^2] (module docstring);
    0 if the hold ends still climbing past the target."""
    if a_m_s2 <= 0.0:
        return 0.0
    v = max(v_m_s, 0.0)                             # a climb (already falling: no height to spend)
    u = a_m_s2 * hold_s - v                         # speed down when the hold ends (<= 0: still climbing)
    if u <= 0.0:
        return 0.0
    h = v * v / (2.0 * a_m_s2)
    fall = u * u / (2.0 * a_m_s2) + u * lag_s + u * u / (2.0 * b_up_m_s2)
    return max(d_m - h, 0.0) + fall


def held_climb_brake_max(d_m: float, v_m_s: float, hold_s: float, lag_s: float, b_up_m_s2: float,
                         margin_m: float, a_hi_m_s2: float) -> float:
    """The largest downward deceleration in [0, a_hi] [m/s^2] a climb may hold (climb_brake_fall_m <= margin_m).
    The set that may be held is an interval from 0 (the fall grows with a; below v / hold_s nothing falls)."""
    for name, val in (("hold_s", hold_s), ("b_up_m_s2", b_up_m_s2), ("margin_m", margin_m), ("a_hi_m_s2", a_hi_m_s2)):
        if not (val > 0.0 and math.isfinite(val)):
            raise ValueError(f"{name} must be a finite number > 0, got {val!r}")

    def fall(a):
        return climb_brake_fall_m(a, d_m, v_m_s, hold_s, lag_s, b_up_m_s2)
    if fall(a_hi_m_s2) <= margin_m:
        return a_hi_m_s2
    lo, hi = 0.0, a_hi_m_s2
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if fall(mid) <= margin_m:
            lo = mid
        else:
            hi = mid
    return lo


def climb_brake_cut(gov, ctl, st, brake_m_s2: float) -> float | None:
    """The downward deceleration [m/s^2] to send in place of the one this tick's setpoint asks (brake_m_s2; FreezeGovernor
    gov, controller ctl, measured state st), or None when nothing is cut: not a climb toward a target above, a recovery
    (its braking is the guard's own, freeze.py _z_limit), a braking within the plan's (the z shaper's as built, or its
    climb braking a_brake_climb; on offboard/climbhold.py's profile, gov.climb_profile, its tail's a(v) at the measured
    speed) or one whose held fall stays within the margin. The cut is to the larger of the plan's
    braking and held_climb_brake_max (at most 0.9 g: controller.py's thrust floor). The bisection runs only on a tick
    that brakes beyond the plan and would fall too far (the hot path: every climbing tick asks this)."""
    if gov.recovering:
        return None
    d, v = ctl.target[2] - st[6], st[7]
    if d <= 0.0 or v <= 0.0:
        return None
    prof = getattr(gov, "climb_profile", None)
    if prof is not None:                             # the plan brakes on climbhold.py's profile: at a(v) at this speed
        plan = prof.brake_m_s2(v)
    else:
        bc = getattr(ctl.shape_z, "a_brake_climb", None)
        plan = max(gov.z0[1], bc) if isinstance(bc, float) else gov.z0[1]
    if brake_m_s2 <= plan:
        return None
    a_hi = 0.9 * ctl.c.gravity_m_s2
    if brake_m_s2 <= a_hi and climb_brake_fall_m(brake_m_s2, d, v, gov.T, gov.lag_z_s, gov.z_phys[0]) <= gov.margin_m:
        return None                                  # the largest holdable braking is at least this one
    cap = max(plan, held_climb_brake_max(d, v, gov.T, gov.lag_z_s, gov.z_phys[0], gov.margin_m, a_hi))
    return cap if brake_m_s2 > cap else None
