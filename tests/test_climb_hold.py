"""A climb's approach a freeze can hold (quadlink/offboard/climbhold.py, StepShaper.climb_cap): the profile against
heldbrake's fall model at every point, its closed forms (the fall from rest, the coast bound), that it is the fastest
such braking (a little more anywhere breaks the bound), and the shaper flying it (climbs only; off = as before)."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.control.reference import StepShaper
from quadlink.core.ops import ARRAY
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.braking import speed_limit
from quadlink.offboard.climbhold import ClimbHoldProfile, install
from quadlink.offboard.freeze import FreezeGovernor
from quadlink.offboard.heldbrake import climb_brake_fall_m

T, L, M = 0.65, 0.1, 0.5
B, B_UP, V_MAX, K = 5.564, 6.4, 13.79, 6.0          # fly's robust_inner plan, the bundled vehicle's up envelope
CASES = [(T, L, M, B, B_UP, V_MAX, K), (0.35, 0.1, 0.5, 8.0, 3.0, 10.0, 6.0), (1.05, 0.1, 0.5, 3.0, 12.0, 10.0, 6.0),
         (T, L, 0.3, B, B_UP, V_MAX, 12.0), (T, 0.0, M, B, 2.0, 6.0, 3.0)]


def _grid(p, n=3000):
    top = p._d[-1]
    return [top * (i / n) ** 2 for i in range(1, n + 1)]


@pytest.mark.parametrize("args", CASES)
@pytest.mark.parametrize("coast", [False, True])
def test_every_point_of_the_profile_may_be_held(args, coast):
    """At every distance e below the target the profile's deceleration there, held for T, then the lag, then the
    recovery's up braking, ends within the margin (heldbrake.climb_brake_fall_m, its own test integrates it)."""
    p = ClimbHoldProfile(*args, coast=coast)
    m = args[2]
    worst = max(p.fall_m(e) for e in _grid(p))
    assert worst <= m + 1e-3
    assert worst > 0.9 * m                               # the bound is reached: the profile is not slower than it


def test_the_fall_from_rest_closed_form():
    """At the target (v = 0) the held deceleration a0 solves a T^2/2 + a T L + (a T)^2 / (2 b_up) = m."""
    p = ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K)
    qa, qb, qc = T * T / (2.0 * B_UP), T * T / 2.0 + T * L, -M
    a0 = (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)
    assert p.a0 == pytest.approx(a0, rel=1e-6)
    assert 1.4 < a0 < 1.7                                 # ~1.5 m/s^2 on the bundled vehicle


def test_the_tail_is_the_largest_braking_that_may_be_held():
    """Above the line and below the plan's b, braking 3 % harder at the tail's own state falls past the margin; a
    little above the profile's speed (the same braking) falls past it too -- the tail is on the bound, not inside."""
    p = ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K)
    n = 0
    for v in [0.5 + 0.25 * i for i in range(8)]:
        a, d = p.brake_m_s2(v), p.stop_distance_m(v)
        if a >= 0.99 * B:
            continue
        n += 1
        assert climb_brake_fall_m(a, d, v, T, L, B_UP) == pytest.approx(M, abs=5e-3)
        assert climb_brake_fall_m(1.03 * a, d, v, T, L, B_UP) > M
    assert n >= 6
    assert p.brake_m_s2(1.8) < 0.85 * B                  # from 1.8 m/s the plan's 5.56 m/s^2 is not held (0.88 m)
    assert climb_brake_fall_m(B, B * 0 + 1.8 ** 2 / (2 * B) + 0.1, 1.8, T, L, B_UP) > M


def test_the_tail_meets_the_plans_braking_and_the_shapers_line():
    p = ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K)
    assert p.brake_m_s2(4.0) == pytest.approx(B, rel=1e-5)   # fast: the plan's braking
    v = 0.5 * p.v_line
    assert p.speed(v / K) == pytest.approx(v, rel=1e-6)  # slow: the shaper's final line v = k e
    assert p.brake_m_s2(v) == pytest.approx(K * v, rel=1e-6)
    speeds = [p.speed(e) for e in _grid(p, 500)]
    assert all(b >= a for a, b in zip(speeds, speeds[1:]))      # faster farther from the target


@pytest.mark.parametrize("e", [0.05, 0.3, 1.0, 1.49, 3.0, 8.0])
def test_the_coast_bound_closed_form(e):
    """coast: v (T + L) + v^2 / (2 b) <= e + m, with equality where it binds."""
    p = ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K, coast=True)
    v = p.speed(e)
    assert v * (T + L) + v * v / (2.0 * B) <= e + M + 1e-9
    c = -B * (T + L) + math.sqrt((B * (T + L)) ** 2 + 2.0 * B * (e + M))
    assert p.coast_speed(e) == pytest.approx(c, rel=1e-9)
    if e >= 0.3:
        assert v == pytest.approx(c, rel=1e-9)          # it binds away from the final line
    assert ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K).speed(e) >= v


def test_the_rotorpy_turn_state_is_not_allowed():
    """RotorPy rates (3, -2, -4) @ -135: 2.78 m/s at 1.49 m short coasted 0.6 s to 0.97 m past; the coast bound there
    allows ~2.1 m/s (the recovery at the plan's 5.56 m/s^2)."""
    p = ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K, coast=True)
    assert 2.0 < p.speed(1.49) < 2.3


def _climb(target, cap):
    s = StepShaper(V_MAX, 6.0, 1.0 / 250.0, a_max_neg=B)
    s.reset(0.0)
    s.climb_cap = cap
    return s, [s.step(target) for _ in range(1500)]


def test_the_shaper_keeps_to_the_profile_on_a_climb():
    p = ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K)
    s = StepShaper(V_MAX, 6.0, 1.0 / 250.0, a_max_neg=B, smooth_s=0.0)
    s.reset(0.0)
    s.climb_cap = p.speed
    for _ in range(1500):
        e = 10.0 - s.r - s.v * s.tau
        assert s.v <= p.speed(max(e, 0.0)) + B * (s.tau + s.dt) or e <= 0.0    # the velocity lag tau
        s.step(10.0)
    assert s.r == pytest.approx(10.0, abs=1e-3)
    _, off = _climb(10.0, None)
    _, on = _climb(10.0, p.speed)
    t_off = next(i for i, o in enumerate(off) if abs(o[0] - 10.0) < 0.2)
    t_on = next(i for i, o in enumerate(on) if abs(o[0] - 10.0) < 0.2)
    assert 0 < t_on - t_off < 0.3 * 250                    # the tail costs < 0.3 s into the 2 % band


def test_descents_and_no_cap_are_as_before():
    p = ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K, coast=True)
    _, off = _climb(-6.0, None)
    _, on = _climb(-6.0, p.speed)
    assert on == off                                      # bit for bit: a descent is not capped
    _, ref = _climb(4.0, None)
    s = StepShaper(V_MAX, 6.0, 1.0 / 250.0, a_max_neg=B)
    s.reset(0.0)
    assert [s.step(4.0) for _ in range(1500)] == ref      # climb_cap None: the shaper as before


def test_a_batch_shaper_refuses_the_cap():
    s = StepShaper(V_MAX, 6.0, 1.0 / 250.0, ops=ARRAY, a_max_neg=B)
    s.reset(0.0)
    s.climb_cap = ClimbHoldProfile(T, L, M, B, B_UP, V_MAX, K).speed
    with pytest.raises(NotImplementedError):
        s.step(3.0)


@pytest.mark.parametrize("output, coast", [("attitude", False), ("rates", True)])
def test_install_takes_the_guards_numbers(output, coast):
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output=output)
    st = [0.0] * 12
    ctl.start(st, (0.0, 0.0, 5.0), 0.0)
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0))
    p = install(gov, ctl)
    assert (p.T, p.L, p.m, p.b, p.b_up, p.coast) == (gov.T, gov.lag_z_s, 0.5, gov.z0[1], gov.z_phys[0], coast)
    assert ctl.shape_z.climb_cap == p.speed


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_bad_parameters_are_named(bad):
    with pytest.raises(ValueError, match="margin_m"):
        ClimbHoldProfile(T, L, bad, B, B_UP, V_MAX, K)
    with pytest.raises(ValueError, match="brake_up_m_s2"):
        ClimbHoldProfile(T, L, M, B, bad, V_MAX, K)


def test_with_the_profile_the_climb_brake_cap_counts_the_profiles_braking():
    """heldbrake.climb_brake_cut never cuts the plan's own braking: with the profile that is a(v), not the plan's
    5.56 m/s^2. 0.45 m short at 2.0 m/s (ArduPilot attitude (10, -10, -10) with a 30 ms late estimate, 0.6 s at 0.76):
    the feedback's braking of ~7 m/s^2 is cut to 5.56 without the profile (the plan's b, although its held fall is
    0.67 m) and to what may be held with it."""
    from quadlink.offboard.heldbrake import climb_brake_cut, held_climb_brake_max
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="attitude")
    st = [0.0] * 12
    st[6], st[7] = 9.55, 2.0
    ctl.start(st, (10.0, 10.0, 10.0), 0.0)
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0),
                         climb_brake_cap=True)
    gov.apply(ctl)
    assert climb_brake_cut(gov, ctl, st, 7.0) == pytest.approx(gov.z0[1])
    assert climb_brake_fall_m(gov.z0[1], 0.45, 2.0, gov.T, gov.lag_z_s, gov.z_phys[0]) > 0.5
    p = install(gov, ctl)
    cut = climb_brake_cut(gov, ctl, st, 7.0)
    held = held_climb_brake_max(0.45, 2.0, gov.T, gov.lag_z_s, gov.z_phys[0], 0.5, 0.9 * ctl.c.gravity_m_s2)
    assert cut == pytest.approx(max(p.brake_m_s2(2.0), held), rel=1e-9)
    assert cut < gov.z0[1]
    assert climb_brake_cut(gov, ctl, st, 0.9 * p.brake_m_s2(2.0)) is None      # within the profile's: not cut


@pytest.mark.parametrize("output, switch, rate_inv, on", [
    ("rates", True, None, True), ("rates", True, object(), False),        # never through RotorPy's inversion
    ("rates", None, None, True), ("attitude", None, None, True),          # the default: on for both outputs (ATT19)
    ("attitude", True, None, True), ("rates", False, None, False),        # the switch either way
    ("attitude", False, None, False)])
def test_the_switch_installs_it_but_not_through_rotorpys_inversion(output, switch, rate_inv, on):
    """freeze_climb_profile installs the profile (phases.make_freeze_governor), except through RotorPy's torque-law
    inversion (a held torque, not a held rate: its rates turn lost its nominal y with it); by default (None) on both
    outputs. On the attitude output the climb brake cap counts a(v) only in a fast climb on a trusted thrust map
    (offboard/climbtrust.py: tests/test_climb_profile_attitude.py)."""
    import types

    from quadlink.offboard.config import FlyConfig
    from quadlink.offboard.inner import InnerResponse
    from quadlink.offboard.phases import make_freeze_governor
    g = load_gains("robust_inner")
    ctl = SMCController(load_airframe(), g, 250.0, output=output)
    ctl.start([0.0] * 12, (0.0, 0.0, 5.0), 0.0)
    assert FlyConfig().freeze_climb_profile is None
    f = types.SimpleNamespace(cfg=FlyConfig(output=output, freeze_climb_profile=switch), ctl=ctl, gains=g,
                              reaction_lag_s=0.2, rate_inv=rate_inv, response=InnerResponse(), tmap=None,
                              say=lambda *a: None)            # response, tmap: as compensate.configure sets them
    gov = make_freeze_governor(f)
    assert (ctl.shape_z.climb_cap is not None) == on
    assert (getattr(gov, "climb_profile", None) is not None) == on


@pytest.mark.parametrize("e", [0.3, 0.6, 1.11, 2.0, 4.0])
def test_the_coast_bound_is_the_rates_clamps_own_limit(e):
    """Why the coast bound may not be loosened alone (session 19, ZSET19): on the rates output the guard's z clamp
    floors a held climb's acceleration at 0 (freeze.py _z_limit), so what a freeze may hold on the coast curve is a
    coast -- the curve is exactly where that floor starts to bind (accel_limit = 0), and a held coast from it ends
    the margin past the target, no less: no slack in T, L or m (a looser coast margin needs a clamp that brakes a
    held climb; this test then changes with it). b is the plan's braking, not the recovery's boosted min(1.4 b, 0.9 g)
    = 7.79 m/s^2: that allows 2-8 % more speed, and the one real coast measured (session 18, ArduPilot rates, real
    time: 2.13 m/s 1.11 m short, held ~0.67 s > T) went exactly L + 7.79's distance after its resume -- b's is the
    only room the bound has for a hold longer than T."""
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="rates")
    ctl.start([0.0] * 12, (0.0, 0.0, 10.0), 0.0)
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0),
                         climb_brake_cap=True)
    p = install(gov, ctl)
    st = [0.0] * 12
    st[6] = 10.0 - e
    d = ctl.target[2] - st[6]
    v = p.coast_speed(d)
    assert p.speed(d) == pytest.approx(v, rel=1e-9)       # the coast bound is the cap here (not the tail)
    st[7] = v
    assert gov._z_limit(ctl, st)[1] == pytest.approx(0.0, abs=1e-6)     # the clamp's floor: a held coast
    st[7] = 1.02 * v
    assert gov._z_limit(ctl, st)[1] == 0.0                               # faster: still a coast (floored at 0)
    b, b_rec = gov.z0[1], min(gov.boost * gov.z0[1], gov.z_phys[1])
    past = v * (gov.T + gov.lag_z_s) + v * v / (2.0 * b) - d
    assert past == pytest.approx(gov.margin_m, abs=1e-9)
    lo = speed_limit(d, gov.T, gov.lag_z_s, b_rec, gov.margin_m)           # the bound with the recovery's braking
    assert lo > v and lo * (gov.T + gov.lag_z_s) + lo * lo / (2.0 * b) - d > gov.margin_m
