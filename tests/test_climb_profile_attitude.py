"""The attitude output's climb profile (ATT19, session 19; phases.make_freeze_governor, offboard/climbtrust.py): on by
default; the climb brake cap (heldbrake.climb_brake_cut) counts the tail's a(v) as its floor only in a fast climb
(>= SLOW_M_S[1]) on a trusted thrust map (the in-flight thrust-scale estimate <= 1 + MAP_TRUST), the plan's constant
braking b elsewhere.

The mechanisms these tests pin (docs/flying-real-vehicles.md "Session 19: the attitude output's climb profile"): (1) a
20 % high hover throttle (PX4 (3, -2, -4), --hover-throttle 0.597) fits a map that overstates the braking of low
thrust, so the z loop asks ~30 % more model braking than a(v); the cap cut it there, the vehicle ran ahead of its
plan, the z loop saturated (U1 = 0 at 1.04 m/s, 0.21 m short: the state below, from the flight's internals.npz), and
the thrust raised to g - a(v) along the tilt the position loop had set for its 0.1 g force floor (-0.41 rad) braked x
at 2-3 x its plan: 0.39 m behind its reference, x / y 2.01 x offline. (2) Near the target a(v) is below what may be
held there (~1.6-1.8 m/s^2): with a 30 ms late estimate every rising jitter's braking beyond it was cut and x/y circled
the target. Where a(v) stays: a fast climb past its tail with a late estimate (tests/test_held_climb_brake.py).
"""
from __future__ import annotations

import math
import types

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.climbtrust import MAP_TRUST, SLOW_M_S, MapTrustedBraking
from quadlink.offboard.config import FlyConfig
from quadlink.offboard.heldbrake import climb_brake_cut
from quadlink.offboard.phases import make_freeze_governor
from quadlink.offboard.thrustmap import OutputChain, ThrustMap, force_curve

TARGET = (3.0, 2.0, 4.0)                     # paper frame: NED (3, -2, -4)
WEIGHT_N, THRUST_MAX_N, HOVER = 6.3765, 12.82, 0.4974     # the bundled PX4 (THR_MDL_FAC 0.5)


def _map(hover, converged=True):
    """fly's thrust map for a told hover throttle, its scale where the in-flight estimate converges (the true hover)."""
    chain = OutputChain("px4", thr_mdl_fac=0.5)
    force, _ = force_curve(chain, hover, WEIGHT_N, THRUST_MAX_N)
    tm = ThrustMap(hover, WEIGHT_N, force=force)
    if converged:
        tm.scale = WEIGHT_N / force(HOVER)
    return tm


def _flight(output, switch=None, rate_inv=None, tmap=None, kind="px4"):
    g = load_gains("robust_inner")
    ctl = SMCController(load_airframe(), g, 250.0, output=output)
    ctl.start([0.0] * 12, TARGET, 0.0)
    f = types.SimpleNamespace(cfg=FlyConfig(output=output, freeze_climb_profile=switch), ctl=ctl, gains=g,
                              reaction_lag_s=0.234, rate_inv=rate_inv, tmap=tmap, say=lambda *a: None,
                              response=types.SimpleNamespace(kind=kind))
    gov = make_freeze_governor(f)
    if gov is not None:
        gov.apply(ctl)                               # the tick's limits (tick.py: before the position loop)
    return gov, ctl


def _top_state():
    """The wrong-hover flight's state with a(v) always counted, 2.10 s into the step (internals.npz)."""
    st = [0.0] * 12
    st[0], st[1], st[2], st[3], st[4], st[5] = 0.1182, 0.7174, -0.1733, -1.111, -0.0074, 0.0322
    st[6], st[7], st[8], st[9], st[10], st[11] = 3.7946, 1.0383, 2.3653, 1.3243, 1.575, 0.8871
    return st


@pytest.mark.parametrize("output, switch, rate_inv, kind, shaped, floor", [
    ("attitude", None, None, "px4", True, "trusted"),     # the default now: the tail on the plan, the floor behind
    ("attitude", None, None, "ardupilot", True, "trusted"),   # the map
    ("attitude", True, None, "px4", True, "trusted"),
    ("attitude", None, None, "rotorpy", True, None),      # RotorPy's attitude output: the tail, the floor b
    ("attitude", False, None, "px4", False, None),
    ("attitude", None, object(), "rotorpy", False, None),  # never through RotorPy's inversion
    ("rates", None, None, "px4", True, "a(v)"),          # the rates output as before (683384f): the profile itself
    ("rates", None, None, "rotorpy", True, "a(v)"),
    ("rates", False, None, "px4", False, None)])
def test_the_attitude_default_shapes_the_plan_and_puts_its_floor_behind_the_map(output, switch, rate_inv, kind, shaped,
                                                                               floor):
    tm = _map(0.597)
    gov, ctl = _flight(output, switch, rate_inv, tmap=tm, kind=kind)
    assert FlyConfig().freeze_climb_profile is None
    assert (ctl.shape_z.climb_cap is not None) == shaped
    cp = getattr(gov, "climb_profile", None)
    if floor is None:
        assert cp is None
    elif floor == "a(v)":
        assert cp is ctl.shape_z.climb_cap.__self__
    else:
        assert isinstance(cp, MapTrustedBraking) and cp.prof is ctl.shape_z.climb_cap.__self__ and cp.tmap is tm


def test_a_wrong_hover_point_is_what_the_scale_estimate_flags():
    """The map fitted to a hover throttle 20 % high, its scale converged at the true hover: the braking the vehicle
    gets is ~25 % less than the map's at 2-5 m/s^2, and the scale is past 1 + MAP_TRUST; at +5 % neither. At -20 % the
    error goes the other way (more braking than the map's): the floor stays a(v) (one-sided)."""
    m, g = WEIGHT_N / 9.81, 9.81
    true, _ = force_curve(OutputChain("px4", thr_mdl_fac=0.5), HOVER, WEIGHT_N, THRUST_MAX_N)

    def got(tm, a):
        return g - true(tm.setpoint(m * (g - a))) / m
    hi, lo, near = _map(0.597), _map(0.398), _map(0.522)
    assert hi.scale > 1.0 + MAP_TRUST and all(got(hi, a) < 0.8 * a for a in (2.0, 3.5, 5.0))
    assert near.scale < 1.0 + MAP_TRUST and all(got(near, a) > 0.9 * a for a in (2.0, 3.5, 5.0))
    assert lo.scale < 1.0 and all(got(lo, a) > 1.1 * a for a in (2.0, 3.5, 5.0))
    assert _map(HOVER).scale == pytest.approx(1.0, abs=1e-9)


def test_the_floor_follows_the_estimate_and_the_speed_each_tick():
    tm = _map(0.597, converged=False)
    gov, ctl = _flight("attitude", tmap=tm)
    cp, prof = gov.climb_profile, ctl.shape_z.climb_cap.__self__
    lo, hi = SLOW_M_S
    assert cp.brake_m_s2(hi) == prof.brake_m_s2(hi) < prof.b          # scale 1, fast: a(v)
    assert cp.brake_m_s2(2.0) == prof.brake_m_s2(2.0)
    assert cp.brake_m_s2(lo) == cp.brake_m_s2(0.1) == prof.b           # slow: b
    mid = 0.5 * (lo + hi)
    assert cp.brake_m_s2(mid) == pytest.approx(0.5 * (prof.b + prof.brake_m_s2(mid)), rel=1e-12)
    tm.scale = 1.0 + MAP_TRUST + 1e-6
    assert cp.brake_m_s2(2.0) == prof.b and not cp.trusted()
    tm.scale = 0.7
    assert cp.trusted()
    assert MapTrustedBraking(prof, None).trusted() and cp.a0 == prof.a0     # no map: trusted; the rest is the profile's
    with pytest.raises(ValueError, match="tol"):
        MapTrustedBraking(prof, tm, tol=math.nan)


def test_a_braking_the_map_error_asks_beyond_the_tail_is_left_to_the_loop():
    """At the top of the climb (1.04 m/s, 0.21 m short) a braking 30 % beyond the tail's a(v) -- what the map 20 % high
    makes the z loop ask to brake as planned -- is not cut once the estimate has flagged the map; with a trusted map
    (and on the rates output, and on the attitude output in session 18) it is cut toward a(v)."""
    st = _top_state()
    tm = _map(0.597)
    gov, ctl = _flight("attitude", tmap=tm)
    prof = ctl.shape_z.climb_cap.__self__
    ask = 1.3 * prof.brake_m_s2(st[7])
    assert ask < gov.z0[1]
    assert climb_brake_cut(gov, ctl, st, ask) is None
    tm.scale = 1.0
    cut = climb_brake_cut(gov, ctl, st, ask)
    assert cut is not None and cut < ask


def _sent(gov, ctl, st, phi, theta, u1):
    """(horizontal, vertical) specific force [m/s^2] of the command clamp_command sends (attitude output)."""
    ph, th, u = gov.clamp_command(ctl, st, phi, theta, u1)
    f = u / ctl.c.mass_kg
    return math.hypot(f * math.cos(ph) * math.sin(th), f * math.sin(ph)), f * math.cos(ph) * math.cos(th)


def test_the_saturated_command_at_the_top_is_raised_to_the_plans_floor_only():
    """The flight's command there: U1 = 0 (the z loop saturated) at the position loop's tilt (0.26, -0.41 rad, computed
    at its 0.1 g force floor). The cap raises the thrust along that tilt; with the map flagged the vertical force sent
    is g - b (the cap without the profile), with a(v) counted ~1.5 x that horizontally (6.2 against 4.2 m/s^2 up)."""
    st = _top_state()
    tm = _map(0.597)
    gov, ctl = _flight("attitude", tmap=tm)
    g = ctl.c.gravity_m_s2
    ah, fz = _sent(gov, ctl, st, 0.2638, -0.41, 0.0)
    assert fz == pytest.approx(g - gov.z0[1], rel=1e-6)
    tm.scale = 1.0
    ah1, fz1 = _sent(gov, ctl, st, 0.2638, -0.41, 0.0)
    assert fz1 > fz + 1.5 and ah1 > 1.3 * ah


def test_near_the_target_a_rising_jitters_braking_is_left_to_the_loop():
    """2 cm below the target rising at 0.1 m/s (a late estimate's jitter about the hold), the map trusted: a braking of
    4 m/s^2 is left to the z loop (the floor b at that speed); with the profile's own a(v) (0.6 m/s^2 there, the
    shaper's line) it is cut to what may be held there, ~1.8 m/s^2."""
    from quadlink.offboard.heldbrake import held_climb_brake_max
    st = _top_state()
    st[6], st[7] = TARGET[2] - 0.02, 0.1
    gov, ctl = _flight("attitude", tmap=_map(HOVER))
    assert climb_brake_cut(gov, ctl, st, 4.0) is None
    prof = gov.climb_profile = ctl.shape_z.climb_cap.__self__
    held = held_climb_brake_max(0.02, 0.1, gov.T, gov.lag_z_s, gov.z_phys[0], gov.margin_m, 0.9 * ctl.c.gravity_m_s2)
    cut = climb_brake_cut(gov, ctl, st, 4.0)
    assert cut == pytest.approx(max(prof.brake_m_s2(0.1), held), rel=1e-9) and 1.5 < cut < 2.0


def test_a_fast_climb_past_its_tail_on_a_trusted_map_is_cut_as_with_the_profile():
    """0.45 m short at 2.0 m/s (ArduPilot attitude (10, -10, -10), 30 ms late estimate, 0.6 s at 0.76: 1.04 m off the
    path with the floor b, <= 0.49 m with this): the feedback's ~7 m/s^2 is cut to what may be held there (5.25), not
    to b = 5.56 (its held fall 0.62 m > the margin)."""
    from quadlink.offboard.heldbrake import climb_brake_fall_m, held_climb_brake_max
    g = load_gains("robust_inner")
    ctl = SMCController(load_airframe(), g, 250.0, output="attitude")
    st = [0.0] * 12
    st[6], st[7] = 9.55, 2.0
    ctl.start(st, (10.0, 10.0, 10.0), 0.0)
    f = types.SimpleNamespace(cfg=FlyConfig(output="attitude"), ctl=ctl, gains=g, reaction_lag_s=0.234, rate_inv=None,
                              tmap=_map(HOVER), say=lambda *a: None, response=types.SimpleNamespace(kind="px4"))
    gov = make_freeze_governor(f)
    gov.apply(ctl)
    held = held_climb_brake_max(0.45, 2.0, gov.T, gov.lag_z_s, gov.z_phys[0], 0.5, 0.9 * ctl.c.gravity_m_s2)
    cut = climb_brake_cut(gov, ctl, st, 7.0)
    assert cut == pytest.approx(held, rel=1e-9) and cut < gov.z0[1]
    assert climb_brake_fall_m(gov.z0[1], 0.45, 2.0, gov.T, gov.lag_z_s, gov.z_phys[0]) > 0.5
