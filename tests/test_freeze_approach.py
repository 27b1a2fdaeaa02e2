"""The freeze guard's x/y hold limit and the reference's own braking (quadlink/offboard/freeze.py apply, attitude
output). The limit on the acceleration toward the target that a freeze may hold goes through the planar shaper's
v_max (v + a tau: it then accelerates at a), and a_max stays nominal. Before, the limit was put in a_max, which is
also the deceleration the shaper's braking curve counts on (PlanarShaper: min(a_brake, a_max)), and that lower curve
was never recognised as braking by the guard (whose curve is a_brake's): an approach under the limit braked at the
hold's *acceleration* limit -- NED (-0.52, 0.11, -0.78) planned 0.46 m/s^2 where 2.08 was the budget, and fly's
(1, 1, -1) settled x/y in 2.59 s against the offline's 2.24 s (after: 2.18 s)."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import A_FLOOR_M_S2, FreezeGovernor, accel_limit
from testkit import flightmatrix as fm

AF = load_airframe()


def _mid_approach(output="attitude"):
    """The flight's state 0.3 m short of a 0.52 m move at 0.52 m/s while the vertical reference still climbs (the
    x/y braking counts on the worst-case tilt room, 2.08 m/s^2): the hold limit is positive and under a0."""
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output=output)
    ctl.start([0.0] * 12, (0.52, 0.0, 0.78), 0.0)
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0))
    sxy, sz = ctl.shape_xy, ctl.shape_z
    sxy.rx, sxy.vx = 0.22, 0.52
    sz.r, sz.v = 0.37, 0.94
    return ctl, gov


def test_the_hold_limit_goes_through_the_speed_limit_not_the_braking():
    ctl, gov = _mid_approach()
    sxy = ctl.shape_xy
    a0 = gov.xy0
    gov.apply(ctl)
    a = accel_limit(0.30, 0.52, gov.T, gov.lag_xy_s, gov.xy_braking(ctl), gov.margin_m)
    assert 0.0 < a < a0                                 # the case: limited, not braking yet
    assert sxy.a_max == a0                              # before: a (the braking curve's deceleration too)
    assert sxy.v_max == pytest.approx(0.52 + max(a, A_FLOOR_M_S2) * sxy.tau)
    sxy.step(0.52, 0.0, None, ctl.budget_worst)
    assert sxy.ax == pytest.approx(max(a, A_FLOOR_M_S2), rel=1e-6)   # still accelerates at exactly the hold limit


def test_the_rates_output_keeps_its_braking_at_the_hold_limit():
    """Braking at the budget from a small step's low speed asks the rates output for pitch-back rates that its held
    braking-rate bound cuts: NED (1.19, 0.35, -1.55) @ 37 overshot 2.1 % (0.7 % before). The rates output keeps the
    limit in a_max."""
    ctl, gov = _mid_approach("rates")
    gov.apply(ctl)
    a = accel_limit(0.30, 0.52, gov.T, gov.lag_xy_s, gov.xy_braking(ctl), gov.margin_m)
    assert 0.0 < a < gov.xy0 and ctl.shape_xy.a_max == pytest.approx(max(a, A_FLOOR_M_S2))


def test_a_one_metre_diagonal_settles_like_the_offline(tmp_path):
    """Lockstep, PX4 attitude, NED (1, 1, -1), no turn: x/y settle within 1.05 x the offline (2.24 s); with the braking
    at the hold limit 2.59 s (1.16 x)."""
    o = fm.judge(fm.run_case(fm.Case("px4", "attitude", "1,1,-1", fly_args=("--no-plots",)), tmp_path / "flight"))
    assert o.ok, f"{o.failures}\n{o.log_tail}"
    r = fm.row(o)
    assert r["x_ratio"] <= 1.05 and r["y_ratio"] <= 1.05, (r["x_ratio"], r["y_ratio"])
