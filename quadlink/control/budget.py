"""The x/y reference's acceleration budget: what the vertical plan leaves, minus the feedback's reserve [ours].

Each tick the horizontal reference (reference.PlanarShaper) gets two numbers from the vertical one
(reference.StepShaper): `budget`, the acceleration it may use this tick, and `a_brake`, the deceleration its
braking curve may count on for the rest of the move (a_brake <= every future budget keeps it from overshooting;
docs/control.md 4 and 11.3). Both are the *reference envelope* at a vertical specific force f_z,

    env(f_z) = envelope_fraction * min(f_z tan(tilt_max - reserve_tilt),  sqrt((f_max - reserve_thrust)^2 - f_z^2)),

i.e. the tilt/thrust envelope the vehicle has at f_z minus an explicit reserve for the feedback: a tilt angle
(`reserve_tilt_deg`, the limiting side at hover and in descents, where f_z is small) and a radius of the thrust
circle (`reserve_thrust_m_s2`, the limiting side in a fast climb), on top of the share `envelope_fraction`.
Whatever the phase of z (accelerating, cruising or braking, up or down, or at rest: a horizontal-only step), the
reference never plans on the tilt the feedback needs to reject its own errors. The defaults (0, 0) are the envelope
as before (the paper's gains fly exactly as before).

Everything works on floats and on (N,) arrays with per-vehicle gains (ops).
"""
from __future__ import annotations

import math

from quadlink.control import climbaim, jointplan, rotorceiling, windpush
from quadlink.control.reference import DelayLine, two_stage_braking
from quadlink.core.ops import SCALAR


def stop_time(e, v, a_brake, ops=SCALAR):
    """Time [s] to come to rest at a target e [m] ahead (signed, as v [m/s]) braking at a_brake [m/s^2]: the braking
    time |v|/a_brake plus, if the stop falls short of the target, the rest of the distance at max(|v|, 0.5 m/s) --
    the vertical reference's t_z of brake_after_z, for any state (the vehicle's own). Moving away from the target
    (e v < 0) adds the way back at the same pace: a longer time, the safe side for the x/y plan that waits on it."""
    ae, av = ops.fabs(e), ops.fabs(v)
    away = e * v < 0.0
    d = ops.where(away, ae + av * av / a_brake, ops.maximum(ae - av * av / (2.0 * a_brake), 0.0))
    return av / a_brake + d / ops.maximum(av, 0.5)


def setup(ctl, g, rate_hz: float) -> None:
    """The session-6 reference fields on a controller (after its shapers exist): the envelope's tilt and thrust
    reserves, the x/y feedback's delay lines (None = off), the tilt lead factor (None = off), and, for observer laws
    (their vertical limit follows kappa_hat), the descent's held braking deceleration (reference.StepShaper)."""
    ops = ctl.ops
    ctl.tan_ref = reference_tilt(g, ops, ops is SCALAR)
    ctl.reserve_thrust = g.reserve_thrust_m_s2
    d = g.xy_feedback_delay_s
    ctl.delay_xy = None if isinstance(d, float) and d == 0.0 else (DelayLine(d * rate_hz), DelayLine(d * rate_hz))
    ctl.tilt_lead = tilt_lead_factor(g)
    bc = g.accel_max_z_brake_climb_m_s2           # a climb's braking deceleration, 0 = accel_z_down (None: off)
    ctl.brake_climb = None if isinstance(bc, float) and bc == 0.0 else \
        ops.minimum(ops.where(bc > 0.0, bc, ctl.accel_z_down), BRAKE_CLIMB_MAX_G * ctl.c.gravity_m_s2)
    fr = g.brake_climb_margin_fraction            # ... as a share of the estimated up margin (observer laws)
    ctl.brake_climb_cap = ctl.brake_climb         # the share's ceiling (the field's value)
    ctl.brake_climb_frac = None if (isinstance(fr, float) and fr == 0.0) or ctl.brake_climb is None \
        or not ctl.observe else fr
    c = g.brake_climb_collective_fraction
    ctl.brake_climb_collective = None if isinstance(c, float) and c == 0.0 else c
    fl = g.brake_climb_floor_m_s2                # ... and at least this (the weak vehicles; None: the down limit)
    ctl.brake_climb_floor = None if isinstance(fl, float) and fl == 0.0 else fl
    ctl.shape_z.a_brake_climb = ctl.brake_climb
    fd = g.brake_descent_margin_fraction          # the descent's braking as a share of the estimated up margin
    ctl.brake_descent_cap = ctl.shape_z.a_brake_descent          # the fixed value (None: the up limit)
    ctl.brake_descent_frac = None if (isinstance(fd, float) and fd == 0.0) or not ctl.observe else fd
    if ctl.observe:
        ctl.shape_z.hold_brake_up()
    fb = g.climb_lag_brake_m_s2                   # a climb the vehicle lags from its start brakes at this (None: off)
    ctl.climb_lag = None if (isinstance(fb, float) and fb == 0.0) or not ctl.observe else \
        (ops.minimum(fb, BRAKE_CLIMB_MAX_G * ctl.c.gravity_m_s2), g.climb_lag_latch_m_s, fb > 0.0, g.climb_lag_xy_share)
    ctl.climb_lag_target = None                   # the move climb_lag_brake watches (a new target: a new move) ...
    ctl.climb_lag_t, ctl.climb_lag_on = 0.0, False  # ... its time [s], latched (per vehicle in a batch)
    ctl.climb_lag_bc = None                       # a batch's climb braking of last tick (None: not set yet)
    ctl.climb_lag_xy = None                       # x/y's climb braking of the latched (low_z; None: the unlatched)
    lm, lv = g.z_plan_lead_max_m, g.z_plan_lead_max_m_s     # the vertical plan governor (None: off)
    off = isinstance(lm, float) and lm == 0.0 and isinstance(lv, float) and lv == 0.0
    ctl.z_plan_lead = None if off else (lm, lv)
    jointplan.setup(ctl, g)                       # the x/y shaper's final gain (shaper_gain_xy_1_s; 0 = as built)
    windpush.setup(ctl, g)                        # the wind's push at rest, learned (wind_push_window_s; 0 = off)
    climbaim.setup(ctl, g)                        # a latched climb's aim above its target (climb_lag_aim_fraction)
    rotorceiling.setup(ctl, g)                    # the learned rotor ceiling for the mixer (rotor_ceiling_floor_fraction)


def govern_z(ctl, state, tz):
    """Before the vertical shaper's tick: bound its plan's lead over the vehicle (reference.StepShaper.govern) by
    z_plan_lead_max_m / z_plan_lead_max_m_s; nothing when both are 0 (the plan as before, bit for bit). Then the x/y
    shaper's gain of this tick (jointplan.gate_gain). Returns the vertical plan's target [m] this tick: tz, or a
    latched lagging climb's aim above it (climbaim.target_z; climb_lag_aim_fraction 0 = tz)."""
    aim = climbaim.target_z(ctl, tz, state[6])    # on last tick's plan, before the bound
    if ctl.z_plan_lead is not None:
        ctl.shape_z.govern(state[6], state[7], *ctl.z_plan_lead)
    jointplan.gate_gain(ctl)                      # the x/y shaper's gain (shaper_gain_xy_1_s; None: as built)
    return aim


# a climb brakes at most at this share of g: the controller floors the vertical specific force at 0.1 g (eq 41's
# thrust never below a tenth of the weight), so a plan braking harder could not be flown
BRAKE_CLIMB_MAX_G = 0.9


def brake_climb_share(ctl, f_max):
    """With brake_climb_margin_fraction r (observer laws): the climb's braking deceleration [m/s^2] this tick,
    clip(min(r (f_max - g), g - c f_max), accel_z_down, accel_max_z_brake_climb), f_max = kappa_hat f_max the
    estimated specific thrust, c = brake_climb_collective_fraction (0: no second term): a weak vehicle (small margin)
    and a strong light one (the braking's collective g - a small against its f_max: little torque room) keep the down
    limit, a vehicle like the nominal brakes harder; with brake_climb_floor_m_s2 = F > 0 instead
    min(clip(r (f_max - g), F, accel_max_z_brake_climb), max(g - c f_max, accel_z_down)): a small margin brakes at F (a
    weak vehicle's time-optimal stop is rotors off; its x/y then waits -- docs/control.md 11.7);
    held while the vertical reference brakes a climb (its braking curve was planned on it: a later, larger kappa_hat
    must not change the deceleration mid-brake, nor a smaller one -- the same rule as the held descent braking)."""
    fr = ctl.brake_climb_frac
    if fr is None:
        return
    ops, shz = ctl.ops, ctl.shape_z
    cap = ctl.brake_climb_cap
    gz = ctl.c.gravity_m_s2
    share = fr * (f_max - gz)
    c = ctl.brake_climb_collective
    fl = ctl.brake_climb_floor
    if c is not None:                             # ... and keep this share of the estimated full thrust (torque room)
        share_c = ops.minimum(share, gz - c * f_max)
    else:
        share_c = share
    want = ops.minimum(ops.maximum(share_c, ctl.accel_z_down), cap)
    if fl is not None:                            # brake_climb_floor_m_s2: a small margin brakes at the floor, the
        floored = ops.minimum(ops.maximum(share, fl), cap)          # collective bound still holds (>= the down limit)
        if c is not None:
            floored = ops.minimum(floored, ops.maximum(gz - c * f_max, ctl.accel_z_down))
        want = floored if isinstance(fl, float) else ops.where(fl > 0.0, floored, want)
    if not isinstance(fr, float):                 # a batch: a vehicle with share 0 keeps the fixed value
        want = ops.where(fr > 0.0, want, cap)
    braking = (shz.v > 0.0) & (shz.a < 0.0)
    ctl.brake_climb = shz.a_brake_climb = ops.where(braking, ctl.brake_climb, want)


# climb_lag_brake watches this long of a move: the plan's first full acceleration, before the governor's lead bound
# binds, is where a vehicle short of vertical authority falls behind (seed 90210: every run of its z tail has s8 < -0.5
# m/s by 0.3 s; at 0.6 s a third of all runs lag that much, strong ones too)
CLIMB_LAG_WINDOW_S = 0.3


def climb_lag_brake(ctl) -> None:
    """With climb_lag_brake_m_s2 F > 0 (observer laws; docs/control.md 11.12): a vehicle whose z sliding variable s8
    (last tick's) falls below -climb_lag_latch_m_s while its vertical plan climbs toward the target, within the
    move's first CLIMB_LAG_WINDOW_S, is latched for the move (a new target starts a new one), and its plan brakes the
    climb at F instead of the down limit (or brake_climb_share's value); the value changes only while the plan does
    not brake a climb (its braking curve was planned on it). Why: such a vehicle climbs at full collective behind a
    plan it cannot follow, and brakes late and hard while it catches it (docs/control.md 11.8); a plan braking at
    F >= the down limit lets it climb longer. The x/y plan (low_z: its worst case, the after-z plan's tilt room and
    stop time) counts on the unlatched braking + climb_lag_xy_share c x (F - it): 0 keeps the unlatched room (more x/y
    budget in the climb, its braking planned on more room than z's braking leaves), 1 plans on F's (docs/control.md
    11.12 measures both)."""
    cl = ctl.climb_lag
    if cl is None:
        return
    fb, latch, on_f, c_xy = cl
    ops, shz = ctl.ops, ctl.shape_z
    scalar = ops is SCALAR
    if ctl.climb_lag_target is not ctl.target:                     # a new move: nothing latched yet
        ctl.climb_lag_target, ctl.climb_lag_t = ctl.target, 0.0
        ctl.climb_lag_on = False if scalar else shz.v * 0.0 > 1.0
    if ctl.climb_lag_t <= CLIMB_LAG_WINDOW_S:
        climbing = (shz.v > 0.0) & (ctl.target[2] - shz.r > 0.0) & (ctl.s[3] < -latch)
        ctl.climb_lag_on = ctl.climb_lag_on | (climbing & on_f)
    ctl.climb_lag_t += ctl.dt
    base = ctl.brake_climb                                          # the unlatched value (None: the down limit)
    braking = (shz.v > 0.0) & (shz.a < 0.0)
    xy_on = not (isinstance(c_xy, float) and c_xy == 0.0)
    if scalar:
        if not braking:
            shz.a_brake_climb = fb if ctl.climb_lag_on else base
            b0 = ctl.accel_z_down if base is None else base
            ctl.climb_lag_xy = b0 + c_xy * (fb - b0) if ctl.climb_lag_on and xy_on else None
        return
    base = ctl.accel_z_down + 0.0 * shz.v if base is None else base
    prev = base if ctl.climb_lag_bc is None else ctl.climb_lag_bc
    ctl.climb_lag_bc = shz.a_brake_climb = ops.where(braking, prev, ops.where(ctl.climb_lag_on, fb, base))
    if xy_on:
        ctl.climb_lag_xy = base + c_xy * (shz.a_brake_climb - base)


def low_z(ctl, up=None):
    """The downward acceleration of the vertical plan [m/s^2] (the low-thrust phase): braking a climb where `up`
    (the target above the reference), starting a descent elsewhere; `up` None: the larger of the two (any move)."""
    bc = ctl.climb_lag_xy                         # climb_lag_brake's latched vehicles (None: none, or share 0)
    bc = ctl.brake_climb if bc is None else bc
    if bc is None:
        return ctl.accel_z_down
    return ctl.ops.maximum(bc, ctl.accel_z_down) if up is None else ctl.ops.where(up, bc, ctl.accel_z_down)


def reference_tilt(g, ops, scalar: bool):
    """tan of the largest tilt the x/y reference may plan with: tilt_max_deg - reserve_tilt_deg."""
    deg = g.tilt_max_deg - g.reserve_tilt_deg
    return math.tan(math.radians(deg)) if scalar else ops.tan(deg * (math.pi / 180.0))


def envelope(ctl, fz, f_max=None):
    """The reference envelope env(fz) [m/s^2] (module docstring); f_max: the specific thrust available (default
    the model's, ctl.f_max)."""
    ops = ctl.ops
    f_ref = (ctl.f_max if f_max is None else f_max) - ctl.reserve_thrust
    return ctl.envelope_fraction * ops.minimum(
        ops.maximum(fz, 0.0) * ctl.tan_ref, ops.sqrt(ops.maximum(f_ref * f_ref - fz * fz, 0.0)))


def envelope_float(ctl, fz):
    """envelope() for one vehicle on floats (the same values, fewer calls)."""
    f_ref = ctl.f_max - ctl.reserve_thrust
    a = (fz if fz > 0.0 else 0.0) * ctl.tan_ref
    q = f_ref * f_ref - fz * fz
    b = math.sqrt(q if q > 0.0 else 0.0)
    return ctl.envelope_fraction * (a if a <= b else b)


def cap_climb(ctl, f_max):
    """The observer laws' cap on the vertical reference's climb (docs/control.md 11.3): the estimated margin f_max - g
    less the z reserve, on the thrust circle that leaves x/y the coupled share a_c where a vehicle has one. Sets
    ctl.shape_z.a_max; returns (coupled, c_on): whether any vehicle of a batch runs the coupled arithmetic, and which."""
    ops, g, gz = ctl.ops, ctl.gains, ctl.c.gravity_m_s2
    margin = (1.0 - g.reserve_z_fraction) * (f_max - gz) - g.reserve_z_m_s2
    a_c = g.coupled_xy_accel_m_s2
    # per vehicle (a batch's Stacked gains hold arrays): `coupled` runs the coupled arithmetic if any vehicle has it,
    # `c_on` selects it per vehicle (a vehicle with a_c = 0 gets exactly the plan without it)
    coupled = not (isinstance(a_c, float) and a_c == 0.0)
    c_on = a_c != 0.0
    if coupled:       # the climb on the thrust circle that leaves x/y the horizontal acceleration a_c
        fz_up = gz + ops.maximum(margin, 0.5)
        margin = ops.where(c_on, ops.sqrt(ops.maximum(fz_up * fz_up - a_c * a_c, 0.0)) - gz, margin)
    ctl.shape_z.a_max = ops.minimum(ctl.accel_z_up, ops.maximum(margin, 0.5))
    brake_climb_share(ctl, f_max)
    climb_lag_brake(ctl)
    fd = ctl.brake_descent_frac
    if fd is not None:  # brake_descent_margin_fraction r: a descent brakes at most max(r (f_max - g), 0.5) (held: StepShaper)
        share, cap = ops.maximum(fd * (f_max - gz), 0.5), ctl.brake_descent_cap
        want = share if cap is None else ops.minimum(share, cap)
        if not isinstance(fd, float):   # a batch: a vehicle with r = 0 keeps the fixed value; None (no fixed value)
            off = ctl.accel_z_up if cap is None else cap    # is the up limit, which a_max never exceeds: the same plan
            want = ops.where(fd > 0.0, want, off)
        ctl.shape_z.a_brake_descent = want
    return coupled, c_on


def observer_budget(ctl, tz, fz_r, f_max, dxh, dyh, coupled, c_on, state):
    """(budget, a_brake) of the observer laws (docs/control.md 11.3): the envelope at the vertical reference's
    specific force fz_r on the *estimated* thrust f_max, minus the tilt the estimated wind needs; while z moves
    the braking curve counts on the worst case of the vertical move or on the after-z plan; the z lag priority."""
    ops, g, gz, shz = ctl.ops, ctl.gains, ctl.c.gravity_m_s2, ctl.shape_z
    reserve = g.reserve_disturbance_fraction * ops.sqrt(dxh * dxh + dyh * dyh)
    budget = ops.maximum(envelope(ctl, fz_r, f_max) - reserve, 0.1)
    low = low_z(ctl, tz - shz.r > 0.0)               # the low-thrust phase of this move: a climb's braking, a descent
    worst = ops.minimum(envelope(ctl, gz - low, f_max), envelope(ctl, gz + shz.brake_up(), f_max))
    z_moving = ops.maximum(ops.fabs(shz.v), ops.fabs(tz - shz.r)) > 1e-3
    a_brake = ops.where(z_moving, ops.maximum(worst - reserve, 0.1), budget)
    lam = g.xy_brake_after_z_fraction
    if coupled or not (isinstance(lam, float) and lam == 0.0):
        on = c_on | (lam != 0.0)              # per vehicle: the plan only where a_c or lambda asks for it
        a_brake = ops.where(z_moving & on, brake_after_z(ctl, tz, f_max, reserve, lam, a_brake, c_on, state),
                            a_brake)
    push = windpush.update(ctl, dxh, dyh, state[9], state[11])     # None: off (wind_push_window_s 0)
    room = a_brake                                   # the braking room before the wind's push (the lag floor's below)
    a_brake = windpush.brake(ctl, a_brake, push, tx=ctl.target[0], ty=ctl.target[1])
    a_brake = hold_brake_plan(ctl, g, a_brake, z_moving)
    k_lag = g.z_lag_priority_1_s
    if not (isinstance(k_lag, float) and k_lag == 0.0):
        # z lag priority (docs/control.md 11.3): the x/y reference may use only what is left at the vertical
        # specific force the z feedback needs to catch up, fz_r - k s8 (last tick's s8 < 0: below / behind the
        # reference) -- never more than at fz_r, and never less than the braking curve counted on (a_brake), so
        # the x/y reference keeps its no-overshoot plan; the wind's push narrows that curve, not this floor
        # (windpush.py: the room before the push, >= the curve's a_brake)
        lag = ops.maximum(envelope(ctl, fz_r - k_lag * lag_s8(ctl, g), f_max) - reserve, 0.1)
        floor = a_brake if push is None else ops.maximum(a_brake, room)
        if coupled:                     # ... and, while z accelerates up, never below the coupled share
            floor = ops.where((shz.a > 0.0) & (tz - shz.r > 0.0), ops.maximum(floor, g.coupled_xy_accel_m_s2),
                              floor)
        budget = ops.maximum(ops.minimum(budget, lag), ops.minimum(floor, budget))
    return budget, a_brake


def hold_brake_plan(ctl, g, a_brake, z_moving):
    """With xy_brake_plan_hold 1: while the vertical reference moves, a_brake is the largest value of this move so
    far (the x/y braking curve planned on it, and the z lag priority's floor min(a_brake, budget) then keeps giving
    it: a plan revised down mid-brake leaves the raw reference above its curve, i.e. overshooting). A new target or
    z at rest starts a new move. 0: a_brake unchanged (bit for bit)."""
    h = g.xy_brake_plan_hold
    if isinstance(h, float) and h == 0.0:
        return a_brake
    ops = ctl.ops
    prev = getattr(ctl, "brake_plan_held", None)
    if prev is None or getattr(ctl, "brake_plan_target", None) is not ctl.target:
        prev = 0.0 * a_brake
    held = ops.where(z_moving & (h > 0.0), ops.maximum(a_brake, prev), a_brake)
    ctl.brake_plan_held = ops.where(z_moving, held, 0.0 * a_brake)     # z at rest: the next move starts afresh
    ctl.brake_plan_target = ctl.target
    return held


def lag_s8(ctl, g):
    """The s8 [m/s] the z lag priority acts on: last tick's, or with z_lag_priority_deadband_m_s s0 > 0 only the part of
    a lag beyond s0, min(s8 + s0, 0) -- a vehicle within s0 of its climb (the nominal one at full thrust, a few tenths
    of a m/s) keeps its x/y budget, one metres behind (a weak vehicle, s8 down to -9 m/s) gets the priority."""
    s8, s0 = ctl.s[3], g.z_lag_priority_deadband_m_s
    if isinstance(s0, float):
        return s8 if s0 == 0.0 else ctl.ops.minimum(s8 + s0, 0.0)
    return ctl.ops.where(s0 > 0.0, ctl.ops.minimum(s8 + s0, 0.0), s8)


def brake_after_z(ctl, tz, f_max, reserve, lam, a_brake, coupled=False, state=None):
    """The x/y braking plan while the vertical reference brakes (docs/control.md 11.3): tilt room a1 (the
    envelope at z's braking specific force) until the vertical reference stops, t_z from now, then
    a1 + lam (a2 - a1) with a2 the envelope at hover; while z still accelerates, the worst case a_brake
    (coupled: the same plan, t_z counting the rest of the climb as a cruise at today's speed: longer, safe).
    With xy_brake_vehicle_z_factor f > 0, t_z is at least f x the same stop time of the vehicle itself
    (measured z, v_z of `state`): a vehicle behind its vertical reference brakes z later than the reference."""
    ops, gz, shz = ctl.ops, ctl.c.gravity_m_s2, ctl.shape_z
    ez = tz - shz.r
    up = ez > 0.0
    a_zb = ops.where(up, low_z(ctl, up), shz.brake_up())                 # the vertical reference's braking
    vz = ops.fabs(shz.v)
    # time until the vertical reference is at rest: cruise (if any) + braking
    t_z = vz / a_zb + ops.maximum(ops.fabs(ez) - vz * vz / (2.0 * a_zb), 0.0) / ops.maximum(vz, 0.5)
    a_max = ctl.shape_xy.a_max
    a1 = ops.minimum(ops.maximum(ops.where(up, envelope(ctl, gz - low_z(ctl, up), f_max),
                                           envelope(ctl, gz + shz.brake_up(), f_max)) - reserve, 0.1), a_max)
    a2u = envelope(ctl, gz, f_max) - reserve
    a2 = ops.minimum(ops.maximum(a2u, a1), a_max)
    j = ctl.gains.xy_joint_schedule                  # 1: t_z is z's own curve's (control/jointplan.py; 0 = as before)
    joint = not (isinstance(j, float) and j == 0.0)
    a2s = a1 + lam * (a2 - a1)
    if joint:
        t_z = jointplan.per_vehicle(j, jointplan.rise_time(ez, shz.v, a_zb, shz.k, shz.tau, a1, a2u, a2s, ops), t_z, ops)
        ctl.joint_t1 = t_z
    f_v = ctl.gains.xy_brake_vehicle_z_factor
    if state is not None and not (isinstance(f_v, float) and f_v == 0.0):
        t_v = stop_time(tz - state[6], state[7], a_zb, ops)
        if joint:
            t_v = jointplan.per_vehicle(j, jointplan.vehicle_rise_time(ctl, tz - state[6], state[7], a_zb, a1, a2u,
                                                                       a2s), t_v, ops)
        t_z = ops.maximum(t_z, f_v * t_v)
    sxy = ctl.shape_xy
    vh = ops.sqrt(sxy.vx * sxy.vx + sxy.vy * sxy.vy)
    plan = ops.minimum(two_stage_braking(vh, t_z, a1, a2s, ops), a_max)
    return ops.where(coupled, plan, ops.where(shz.a * ez > 0.0, a_brake, plan))   # coupled: per vehicle



# the tilt's vertical lead acts only while the vehicle keeps up with its vertical reference (s8 above this): a vehicle
# behind its climb needs the thrust now, and a larger tilt would take it from z (measured: heavy vehicles' z settling
# 3.48 -> 3.83 s without the gate, unchanged with it)
TILT_LEAD_S8_GATE_M_S = 0.1


def tilt_lead_factor(g):
    """tilt_z_lead_s / (T/2), T = jerk_filter_s: the un-smoothed vertical acceleration of the shaper leads the
    smoothed one by T/2, extrapolated to the tilt's lead; None when off (or no smoothing to lead with)."""
    lead, t = g.tilt_z_lead_s, g.jerk_filter_s
    if isinstance(lead, float) and lead == 0.0:
        return None
    if isinstance(t, float):
        return lead / (0.5 * t) if t > 0.0 else None
    import numpy as np
    return np.where(np.asarray(t) > 0.0, lead / np.maximum(0.5 * np.asarray(t), 1e-9), 0.0)


def tilt_lead(ctl, azr, s8):
    """The vertical acceleration the thrust direction is computed with (controller.update_position adds this tick's
    z feedback): the reference's acceleration tilt_z_lead_s ahead while it falls (a climb that starts to brake, a
    descent that starts), this tick's while it rises or while the vehicle lags its vertical reference."""
    ops = ctl.ops
    fall = ops.minimum(ctl.shape_z.a - azr, 0.0)
    return azr + ctl.tilt_lead * fall * ops.where(s8 > -TILT_LEAD_S8_GATE_M_S, 1.0, 0.0)
