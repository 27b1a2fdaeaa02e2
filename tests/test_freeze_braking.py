"""The freeze guard's horizontal stop (quadlink/offboard/braking.py, FreezeGovernor.xy_braking; issue 14,
docs/history/flying-real-vehicles-sessions.md 11.7).

* `Braking(a1, t1, a2)`: a stop at a1 for the first t1 s, a2 afterwards. Its distance is checked against the stop
  integrated step by step, and the guard's limits (the largest speed that may be coasted for the hold and the
  reaction lag, the largest acceleration that may be held) against a simulated freeze: coast / accelerate, react,
  brake on that profile -- it ends exactly at the margin past the target.
* The tilt room after a freeze while z still moves: a climb brakes at most at accel_z_down, and at most at k v_z in
  its final linear region. Before, the worst case (a climb braked at accel_z_down) was counted for the whole stop
  as long as z moved at all -- also while it crept its last millimetres at 0.05 m/s, which capped the x/y approach
  of NED (2, 5, -8) at the speed a 2.08 m/s^2 stop allows instead of 4.81 (x/y 1.64-1.75 x offline).
"""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.braking import Braking, z_rest_after_s
from quadlink.offboard.freeze import FreezeGovernor, accel_limit, speed_limit

AF = load_airframe()


def _stop_sim(v, prof: Braking, dt=1e-5):
    """Distance of the stop integrated in time (the profile applied as a deceleration schedule)."""
    x = t = 0.0
    while v > 0.0:
        a = prof.a1 if t < prof.t1 else prof.a2
        x += v * dt - 0.5 * a * dt * dt if v > a * dt else v * v / (2 * a)
        v -= a * dt
        t += dt
    return x


@pytest.mark.parametrize("v,a1,t1,a2", [(3.0, 2.0, 0.5, 5.0), (0.8, 2.0, 0.5, 5.0), (2.5, 1.5, 0.0, 4.0),
                                        (4.0, 3.0, 2.0, 3.0)])
def test_two_stage_distance_is_the_integrated_stop(v, a1, t1, a2):
    assert Braking(a1, t1, a2).distance(v) == pytest.approx(_stop_sim(v, Braking(a1, t1, a2)), abs=2e-4)


def test_constant_braking_gives_the_closed_forms():
    d, T, L, b, m = 3.0, 0.65, 0.25, 2.08, 0.5
    tl = T + L
    assert speed_limit(d, T, L, b, m) == pytest.approx(b * (-tl + math.sqrt(tl * tl + 2 * (d + m) / b)))
    v = 1.2                                   # u = v + a T on u^2/(2b) + u (T/2 + L) + v T/2 = d + margin
    u = v + accel_limit(d, v, T, L, b, m) * T
    assert u * u / (2 * b) + u * (T / 2 + L) + v * T / 2 == pytest.approx(d + m)


@pytest.mark.parametrize("d", [0.3, 1.5, 4.0, 9.0])
def test_the_limits_stop_exactly_at_the_margin_on_a_two_stage_profile(d):
    T, L, m = 0.65, 0.25, 0.5
    prof = Braking(2.08, 0.7, 4.81)
    v = speed_limit(d, T, L, prof, m)               # coasted for the hold and the reaction, then the stop
    assert v * (T + L) + _stop_sim(v, prof) == pytest.approx(d + m, abs=1e-3)
    v1 = speed_limit(d, T, L, 2.08, m)              # the same stop at a1 throughout
    assert v > v1 if v > prof.switch_m_s else v == pytest.approx(v1)     # the second stage is counted
    v0 = 0.6                                          # hold the largest acceleration, react, stop
    a = accel_limit(d, v0, T, L, prof, m)
    u = v0 + a * T
    assert v0 * T + 0.5 * a * T * T + u * L + _stop_sim(u, prof) == pytest.approx(d + m, abs=1e-3)


def test_z_rest_counts_the_hold_the_braking_and_the_delay():
    # 2 m below the target at 1 m/s, held +1 m/s^2 for 0.6 s: 1.6 m/s, 1.22 m left; brake at 5: 0.32 s, 0.256 m,
    # the rest 0.964 m at 1.6 m/s; plus 0.2 s of delay
    want = 0.6 + 1.6 / 5.0 + (1.22 - 1.6 ** 2 / 10.0) / 1.6 + 0.2
    assert z_rest_after_s(2.0, 1.0, 1.0, 0.6, 5.0, 0.2) == pytest.approx(want)


def _gov():
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="attitude")
    ctl.start([0.0] * 12, (2.0, -5.0, 8.0), 0.0)
    return ctl, FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0))


def test_a_creeping_climb_leaves_the_hover_tilt_room():
    ctl, gov = _gov()
    g = ctl.c.gravity_m_s2
    hover, worst = ctl._envelope_float(g), ctl.budget_worst
    assert worst < 0.5 * hover                         # 2.08 against 4.81 m/s^2 with robust_inner
    sz = ctl.shape_z
    sz.r, sz.v = 7.995, 0.05                           # 5 mm below the target, creeping in
    gov._az_sent = 0.0                                 # hovering: what a freeze would hold
    gov.apply(ctl)
    brk = gov.xy_braking(ctl)
    assert brk.a1 > 0.9 * hover and brk.a2 == pytest.approx(hover)
    assert gov.xy_brake(ctl) == pytest.approx(worst)   # the reference's own braking curve is not changed


def test_a_hard_climb_still_counts_the_worst_case_room():
    ctl, gov = _gov()
    sz = ctl.shape_z
    sz.r, sz.v = 2.0, 4.0                              # mid-climb at 4 m/s, accelerating up
    gov._az_sent = 5.0
    gov.apply(ctl)
    brk = gov.xy_braking(ctl)
    assert brk.a1 == pytest.approx(ctl.budget_worst) and brk.t1 > 0.5
    assert brk.a2 == pytest.approx(ctl._envelope_float(ctl.c.gravity_m_s2))



def test_the_rates_output_counts_the_same_stop_as_the_attitude_output():
    """Session 18: the rates output's stop is the attitude output's two-stage one, not xy_brake's constant worst
    case. That constant was kept while a braking rate held through a freeze was bounded only by tilt_safe (a 0.6 s
    freeze mid-way through ArduPilot's rates 10 m step tilted it 50 deg back, 1.46 m behind the path, history 11.7);
    the held-rate bounds (heldrates.py) bound that rate now, and the constant held the cruise of a near-level 3.2 m
    move to 1.6 m/s (1.72-1.75 x offline). A creeping climb 5 mm below its target leaves the hover room, as above."""
    stops = {}
    for output in ("attitude", "rates"):
        ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output=output)
        ctl.start([0.0] * 12, (2.0, -5.0, 8.0), 0.0)
        gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.32, tilt_max_rad=math.radians(35.0))
        ctl.shape_z.r, ctl.shape_z.v = 7.995, 0.05
        gov._az_sent = 0.0
        gov.apply(ctl)
        brk = gov.xy_braking(ctl)
        stops[output] = (brk.a1, brk.t1, brk.a2)
        hover = ctl._envelope_float(ctl.c.gravity_m_s2)
        assert brk.a1 > 0.9 * hover and brk.a2 == pytest.approx(hover)
        assert gov.xy_brake(ctl) == pytest.approx(ctl.budget_worst)      # the reference's curve: unchanged
        assert ctl.budget_worst < 0.5 * hover
        if output == "rates":                  # through RotorPy's torque-law inversion (a held torque): the constant
            gov.lift_force_held = False
            brk = gov.xy_braking(ctl)
            assert brk.a1 == brk.a2 == pytest.approx(gov.xy_brake(ctl))
    assert stops["rates"] == pytest.approx(stops["attitude"])


def test_the_speed_cap_counts_the_braking_the_reference_does():
    """A reference faster than the speed that may be *coasted* for the hold (a < 0: the command a freeze now holds
    must already brake) decelerates at exactly that limit -- v_max = v + a tau, its velocity lag tau -- not at the
    shaper's full deceleration down to the coast speed. Holding that deceleration, reacting and braking stops at
    the margin (accel_limit). Before, v_max was the coast speed whenever a < 0: the approach of a long step crawled
    at the coast speed of every distance (NED (2, 5, -8): x/y 1.60 x offline attitude, 1.75 x rates)."""
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="attitude")
    ctl.start([0.0] * 12, (6.0, 0.0, 0.0), 0.0)        # a horizontal step: z at rest
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0))
    sxy = ctl.shape_xy
    sxy.rx, sxy.vx = 4.0, 3.0                          # 2 m to go at 3 m/s
    gov.apply(ctl)
    brk = gov.xy_braking(ctl)
    a = accel_limit(2.0, 3.0, gov.T, gov.lag_xy_s, brk, gov.margin_m)
    coast = speed_limit(2.0, gov.T, gov.lag_xy_s, brk, gov.margin_m)
    assert a < 0.0 and coast < 3.0 + a * sxy.tau
    assert sxy.v_max == pytest.approx(3.0 + a * sxy.tau)
    sxy.step(6.0, 0.0)
    assert sxy.ax == pytest.approx(a, rel=0.1)         # decelerates at the limit, not at a_max (6 m/s^2)
    # the stop it stands for: hold a for the freeze, react at the speed that leaves, brake on the profile
    T, L = gov.T, gov.lag_xy_s
    u = 3.0 + a * T
    assert 3.0 * T + 0.5 * a * T * T + u * L + _stop_sim(u, brk) == pytest.approx(2.0 + gov.margin_m, abs=1e-3)
