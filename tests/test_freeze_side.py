"""The rates output's freeze bound across the path (quadlink/offboard/freeze.py _side_rate_bound): a roll/pitch rate
that turns the thrust *sideways*, held through a freeze, banks the vehicle off the path, and only tilt_safe (45 deg)
bounded it. The path criterion is a distance from the path, so the sideways way of a held rate (the ramp through the
hold, the tilt turned back over the reaction lag, then braking) must stay within the margin. Before: a 0.6 s freeze
in a small climb's 169 deg turn (PX4 rates, NED (0.02, -0.07, -0.50) @ -169, vehicle time) held ~0.55 rad/s of
roll into a 19 deg bank and ended 1.10 m beside the path."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor
from testkit import flightmatrix as fm

AF = load_airframe()
G = 9.81
B = 2.08                    # the braking the stop counts on [m/s^2] (fly's budget_worst)


def _gov():
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="rates")
    return FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.32, tilt_max_rad=math.radians(35.0))


def _way_m(v, tilt0, w, T, L, b, dt=1e-4):
    """Sideways way [m], integrated: the tilt integrates the held rate for T (a = g tan(tilt), not its linearization),
    then over L the acceleration goes linearly from where the hold left it to -b (the autopilot turning it back), then
    -b until the vehicle stops."""
    x, t = 0.0, 0.0
    while t < T:
        a = G * math.tan(tilt0 + w * (t + 0.5 * dt))
        x += v * dt + 0.5 * a * dt * dt
        v += a * dt
        t += dt
    a1 = G * math.tan(tilt0 + w * T)
    s = 0.0
    while s < L:
        a = a1 + (-b - a1) * (s + 0.5 * dt) / L
        x += v * dt + 0.5 * a * dt * dt
        v += a * dt
        s += dt
    return x + (v * v / (2.0 * b) if v > 0.0 else 0.0)


def test_a_roll_rate_across_the_path_is_cut_to_the_margin():
    gov = _gov()
    st = [0.0] * 12
    st[6] = 2.0                                     # hovering, heading north, target 3 m north: roll is across
    p, q = gov.rate_bound_xy(1.0, 0.0, st, (3.0, 0.0), B)
    assert q == pytest.approx(0.0, abs=1e-12)       # nothing toward the target was added
    assert 0.0 < p < 1.0
    # a_y = -g tan(phi): a positive roll rate turns the thrust toward -y, the way is that way
    T, L, m = gov.T, gov.lag_xy_s, gov.margin_m
    assert _way_m(0.0, 0.0, 1.0, T, L, B) > 1.0     # uncut: over a metre off the path (the bug)
    way = _way_m(0.0, 0.0, p, T, L, B)
    assert way <= m + 0.02                          # the integrated way of the cut rate (tan vs its linearization)
    assert way >= m - 0.05                          # the largest such rate, not just any
    assert gov.n_side_limited == 1 and gov.n_rate_limited == 0


def test_sideways_drift_counts_and_a_rate_against_it_is_bounded_by_its_way_back():
    gov = _gov()
    st = [0.0] * 12
    st[6], st[11] = 2.0, -0.8                        # drifting 0.8 m/s to -y (across a north-bound path)
    # a rate that turns the thrust to -y (with the drift): less room than from rest
    p_with, _ = gov.rate_bound_xy(1.0, 0.0, list(st), (3.0, 0.0), B)
    p_rest, _ = gov.rate_bound_xy(1.0, 0.0, [0.0] * 6 + [2.0] + [0.0] * 5, (3.0, 0.0), B)
    assert 0.0 <= p_with < p_rest
    assert _way_m(0.8, 0.0, p_with, gov.T, gov.lag_xy_s, B) <= gov.margin_m + 0.02 or p_with == 0.0
    # against the drift (thrust to +y): the drift is braked first, then the vehicle is carried back across: bounded
    p_against, _ = gov.rate_bound_xy(-3.0, 0.0, list(st), (3.0, 0.0), B)
    assert -3.0 < p_against < 0.0
    assert _way_m(-0.8, 0.0, -p_against, gov.T, gov.lag_xy_s, B) <= gov.margin_m + 0.02


def _gov_on_leg(start_xy, target_xy):
    """A governor whose leg runs from start_xy to target_xy (its first apply() records the leg's start)."""
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="rates")
    st = [0.0] * 12
    st[8], st[10], st[6] = start_xy[0], start_xy[1], 2.0
    ctl.start(st, (target_xy[0], target_xy[1], 2.0), 0.0)
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.32, tilt_max_rad=math.radians(35.0))
    gov.apply(ctl)
    return gov


def test_at_the_end_of_an_all_but_vertical_leg_every_direction_is_across():
    gov = _gov_on_leg((1.0, 1.0), (1.03, 1.02))        # a 3.6 cm horizontal leg: the path is vertical
    st = [0.0] * 12
    st[6], st[8], st[10] = 2.0, 1.02, 1.02             # 1 cm from the target: no direction to it
    p, q = gov.rate_bound_xy(0.8, 0.6, st, (1.03, 1.02), B)
    w0, w = math.hypot(0.8, 0.6), math.hypot(p, q)
    assert 0.0 < w < w0
    assert p / w == pytest.approx(0.8 / w0) and q / w == pytest.approx(0.6 / w0)   # the same direction, shortened
    assert _way_m(0.0, 0.0, w, gov.T, gov.lag_xy_s, B) <= gov.margin_m + 0.02


def test_at_the_end_of_a_long_leg_only_the_part_across_it_is_cut():
    """Passing the end of a 3 m leg north at 0.4 m/s: a hard pitch-back (braking, back along the path) is left to the
    toward-target bounds, as before; a roll across the leg is cut."""
    gov = _gov_on_leg((0.0, 0.0), (3.0, 0.0))
    st = [0.0] * 12
    st[6], st[8], st[9] = 2.0, 3.01, 0.4
    assert gov.rate_bound_xy(0.0, -1.3, st, (3.0, 0.0), B) == (0.0, -1.3)
    p, q = gov.rate_bound_xy(1.3, -1.3, st, (3.0, 0.0), B)
    assert q == pytest.approx(-1.3) and 0.0 < p < 1.3


def test_small_rates_and_rates_toward_the_target_pass_the_side_bound():
    gov = _gov()
    st = [0.0] * 12
    st[6] = 2.0
    assert gov.rate_bound_xy(0.1, 0.0, st, (3.0, 0.0), B) == (0.1, 0.0)      # 0.1 rad/s across: a short way
    assert gov._side_rate_bound(0.0, 1.5, st, (3.0, 0.0), B) == (0.0, 1.5)   # all toward the target: not its part
    assert gov.n_rate_limited == 0 and gov.n_side_limited == 0


def test_freeze_in_a_small_climbs_turn_ends_near_the_path(tmp_path):
    """Lockstep, vehicle time (testkit/vfreeze.py): 0.6 s at 0.5 x the offline settling of a 0.5 m climb with a
    169 deg turn on PX4's rates output. Before the side bound: 1.10 m from the path it flies undisturbed."""
    o = fm.judge(fm.run_case(fm.Case("px4", "rates", "0.02,-0.07,-0.50@-169", "vfreeze:0.6@0.5",
                                     fly_args=("--no-plots",)), tmp_path / "flight"))
    assert o.ok, f"{o.failures}\n{o.log_tail}"
    assert o.path_dev_m is not None and o.path_dev_m < 0.85
    link = o.metrics["link"]
    assert link["stalls"] == 1 and link["freeze_side_limited_ticks"] > 0
