"""The x/y braking plan against the time profile of the budget z's plan leaves [ours] (docs/control.md 11.13).

While the vertical reference (reference.StepShaper) brakes a climb at deceleration a, the x/y reference's budget is
the envelope at the low specific force g - a, a1; once z is at rest it is the hover value a2 (budget.brake_after_z:
the x/y braking curve counts on a1 for the next t1 seconds, a2 afterwards, reference.two_stage_braking). How long t1
is decides when x/y brakes: a t1 that is too long brakes it early (the raw plan then runs below its curve and uses
less than its budget when the room comes back), too short overshoots. budget.brake_after_z's t_z counts z braking at
a all the way to rest, then the rest of the distance at max(v, 0.5 m/s). The vertical plan does not do that: it is a
square-root controller (curve v = sqrt(2 a (e - l/2)), l = a / k^2, looked ahead by v tau) that brakes at a only down
to v_l = a / k and then approaches its target on the linear curve v = k e, where its deceleration decays as
a_z(t) = -a_r exp(-k t) (a_r = min(a, k v)). With that, from a state (e, v) on the way to rest:

    cruise      t_c = max(|e| - |v| tau - d_b(|v|), 0) / max(|v|, 0.5),  d_b(v) = v^2/(2a) + a/(2k^2)  (v >= v_l),  v/k  (v < v_l)
    full brake  t_f = max(|v| - v_l, 0) / a
    the decay   the budget rises as b(t) = a2u - (a2u - a1) (a_r / a) exp(-k t), capped at the second stage a2' <= a2u
                (a2u = the uncapped hover value; the envelope's tilt side is linear in f_z, its thrust circle concave,
                so this chord is at or below it). Its equivalent step: the time delta at which a step a1 -> a2' leaves the
                same velocity, delta = integral (a2' - b)+ dt / (a2' - a1); with A = (a2u - a1) a_r / a, c = a2' - a2u <= 0:
                    A + c <= 0: delta = 0;   c = 0: A / k;   else  ((A + c) + c ln(A / -c)) / k  / (a2' - a1)

and t1 = t_c + t_f + delta. The step is on the safe side: before it the true budget is >= a1, and its running integral is
>= the step's at every time after it (the deficits are equal in total), so the true speed is never above the planned one
and the stop is never beyond the planned distance. Moving away from the target (e v < 0) keeps budget.stop_time's time.

xy_joint_schedule 1 uses this t1 for the vertical reference and for the vehicle's own state (xy_brake_vehicle_z_factor);
0 = off (budget.brake_after_z's t_z, bit for bit). shaper_gain_xy_1_s: the x/y shaper's final slope, gated to where its
final approach comes at hover collective (setup, gate_gain). Floats and (N,) arrays (ops).
"""
from __future__ import annotations

import math

from quadlink.core.ops import SCALAR


def _log(x, ops):
    """ln x on floats or arrays (the ops namespace has no log)."""
    if ops is SCALAR:
        return math.log(x)
    import numpy as np
    return np.log(x)


def ramp_delay(a_r, a, k, a1, a2u, a2s, ops=SCALAR):
    """delta [s]: the equivalent step of the budget's rise while z's deceleration decays from a_r (<= a) at rate k [1/s]
    (module docstring); a1 / a2u the budget at z's full braking / at hover [m/s^2], a2s the second stage (<= a2u)."""
    amp = ops.maximum(a2u - a1, 0.0) * a_r / a
    c = ops.minimum(a2s - a2u, 0.0)
    neg = ops.minimum(c, -1e-12)
    with_cap = ((amp + c) + c * _log(ops.maximum(amp, 1e-12) / -neg, ops)) / k
    area = ops.where(amp + c <= 0.0, 0.0, ops.where(c < 0.0, with_cap, amp / k))
    return ops.where(a2s - a1 > 1e-9, area / ops.maximum(a2s - a1, 1e-9), 0.0)


def rise_time(e, v, a, k, tau, a1, a2u, a2s, ops=SCALAR):
    """t1 [s]: the time from now until the x/y budget of z's braking, a1, rises to a2s (as an equivalent step) for the
    vertical plan (or a vehicle flying it) at e [m] from its target with speed v [m/s], braking at a [m/s^2] with the
    shaper's gain k [1/s] and look-ahead tau [s] (module docstring). Moving away from the target: stop_time's time."""
    from quadlink.control.budget import stop_time
    ae, av = ops.fabs(e), ops.fabs(v)
    v_l = a / k
    d_b = ops.where(av >= v_l, av * av / (2.0 * a) + a / (2.0 * k * k), av / k)
    gap = ae - av * tau - d_b
    t_c = ops.maximum(gap, 0.0) / ops.maximum(av, 0.5)
    t_f = ops.maximum(av - v_l, 0.0) / a
    a_r = ops.where(gap > 0.0, a, ops.minimum(a, k * av))
    t1 = t_c + t_f + ramp_delay(a_r, a, k, a1, a2u, a2s, ops)
    return ops.where(e * v < 0.0, stop_time(e, v, a, ops), t1)


def vehicle_rise_time(ctl, e, v, a, a1, a2u, a2s):
    """rise_time of the vehicle's own state [s] on the plan's clock: the vehicle flies the jerk-filtered plan, i.e. the
    raw plan T/2 late (T = jerk_filter_s; reference.MovingAverage), so a vehicle on its plan has the raw plan's rise time
    + T/2; that much is subtracted (floor 0), and what is left is its lag beyond the filter's (a weak vehicle)."""
    shz = ctl.shape_z
    t = rise_time(e, v, a, shz.k, shz.tau, a1, a2u, a2s, ctl.ops)
    return ctl.ops.maximum(t - 0.5 * ctl.gains.jerk_filter_s, 0.0)


def setup(ctl, g) -> None:
    """shaper_gain_xy_1_s k > 0: the x/y shaper's final linear region's slope (reference.PlanarShaper: the common
    SHAPER_GAIN_1_S = 6/s otherwise), with the shaper's own bounds (at least 2 a_max / v_max, at most 0.25 / tau); its
    braking curve sqrt(2 a (d - l/2)) then aims l/2 = a / (2 k^2) short of the target instead of 0.079 m (a = 5.68 m/s^2):
    the plan reaches the 2 % band sooner. Not while the vertical plan descends (gate_gain). 0 = off (bit for bit)."""
    k = g.shaper_gain_xy_1_s
    sxy = getattr(ctl, "shape_xy", None)
    ctl.xy_gain = ctl.joint_t1 = None             # joint_t1: brake_after_z's t1 of last tick (None: off)
    if sxy is None or (isinstance(k, float) and k == 0.0):
        return
    from quadlink.control.reference import SHAPER_GAIN_1_S
    ops = ctl.ops
    k0 = (k if k > 0.0 else SHAPER_GAIN_1_S) if isinstance(k, float) else ops.where(k > 0.0, k, SHAPER_GAIN_1_S)
    ctl.xy_gain = (ops.minimum(ops.maximum(2.0 * sxy.a_max / sxy.v_max, k0), 0.25 / sxy.tau), sxy.k)


# the vertical plan descends: its target this far below it [m], or its speed below -this [m/s]
DESCENT_M = 0.01


def gate_gain(ctl) -> None:
    """Before the shapers' tick: the x/y shaper's gain is shaper_gain_xy_1_s's where its final approach comes at hover
    collective, the shaper's own elsewhere: while the vertical plan descends, and (xy_joint_schedule on) while even the
    quickest x/y stop, |v_xy| / a_max, would end before z's budget rises (last tick's t1 of brake_after_z). Why: at low
    collective the x/y feedforward's tilt costs torque the attitude-priority mixer takes from the thrust (the reason
    preview.XY_MIN_G gates the x/y pre-roll); 12/s with the descent gate alone overshot (0.4, 0.2, -9.3) 5.57 % ungated
    and (-2.2, 1.9, 6.2) 2.55 % (a short x/y move ending while z brakes its climb; S10_ZP 1.49 %; docs/control.md 11.13)."""
    kg = ctl.xy_gain
    if kg is None:
        return
    shz, sxy, ops = ctl.shape_z, ctl.shape_xy, ctl.ops
    down = (ctl.target[2] - shz.r < -DESCENT_M) | (shz.v < -DESCENT_M)
    t1 = getattr(ctl, "joint_t1", None)
    if t1 is not None:                            # x/y's quickest stop ends before z's budget rises: not yet
        vh = ops.sqrt(sxy.vx * sxy.vx + sxy.vy * sxy.vy)
        down = down | (vh < t1 * sxy.a_max)
    ctl.shape_xy.k = ops.where(down, kg[1], kg[0])


def per_vehicle(j, joint, before, ops=SCALAR):
    """xy_joint_schedule j (0 or 1, a float or a batch's (N,) array): the joint value where j is 1, the other where 0."""
    return joint if isinstance(j, float) else ops.where(j > 0.0, joint, before)
