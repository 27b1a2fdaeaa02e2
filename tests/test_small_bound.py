"""bench/small_bound.py's guard-compliant plan (the earliest a small step's x/y plan may reach its 2 % band under the
freeze guard's hold limit) on closed forms, its freeze safety, and its command line (a first step that begins with "-")."""
from __future__ import annotations

import math

import pytest

from benchload import load_bench

pytestmark = pytest.mark.unit


def _mod():
    return load_bench("small_bound")


def test_without_the_guard_the_plan_is_bang_bang_to_the_band_edge():
    m = _mod()
    d0, a, b = 0.715, m.A_MAX, m.B_HOVER
    # accelerate at a, brake at b, at rest on the band's edge: v^2/(2a) + v^2/(2b) = 0.98 d0, t = v/a + v/b
    v = math.sqrt(2.0 * 0.98 * d0 / (1.0 / a + 1.0 / b))
    assert m.plan_arrival_s(d0, guard=False) == pytest.approx(v / a + v / b, abs=5e-3)


def test_the_guarded_plan_can_be_frozen_anywhere_and_stop_within_the_margin():
    """Every state of the guarded plan, held for T at its acceleration, reacted to after L, braked at b, ends at most
    the margin past the target (the freeze guard's criterion): re-run the plan's loop and check each tick."""
    m = _mod()
    d0, T, L, b, mg = 0.715, m.HOLD_S, m.REACTION_S, m.B_HOVER, m.MARGIN_M
    x = v = 0.0
    dt = 5e-4
    worst = -math.inf
    brk = m.Braking(b)
    while d0 - x > 0.02 * d0:
        d = d0 - x
        a = min(m.A_MAX, m.accel_limit(d, v, T, L, brk, mg))
        u = max(v + a * T, 0.0)
        worst = max(worst, v * T + 0.5 * a * T * T + u * L + u * u / (2.0 * b) - d)
        v = min(max(v + a * dt, 0.0), math.sqrt(2.0 * b * (d - 0.02 * d0)))
        x += v * dt
    assert worst <= mg + 1e-3
    assert worst >= mg - 0.05          # and it uses the margin: the bound is the guard's, not a slower plan's


def test_the_guard_costs_a_small_step_far_more_than_a_long_one():
    m = _mod()
    small, long_ = 0.715, 10.0
    cost_small = m.plan_arrival_s(small) / m.plan_arrival_s(small, guard=False)
    cost_long = m.plan_arrival_s(long_) / m.plan_arrival_s(long_, guard=False)
    assert cost_small > 1.5 > 1.25 > cost_long
    # the number docs/flying-real-vehicles.md "Session 20" quotes for G12S's (0.52, -0.49, -0.53) @ -59
    assert m.plan_arrival_s(small) == pytest.approx(1.20, abs=0.02)
    # a wider margin is faster
    assert m.plan_arrival_s(small, margin_m=1.0) < m.plan_arrival_s(small)


def test_first_step_with_a_minus_parses():
    m = _mod()
    a = m.parse_args(["--steps", "-0.63,0.00,-0.11@51;0.5,0,-1", "--margin", "0.7"])
    assert a.steps == "-0.63,0.00,-0.11@51;0.5,0,-1" and a.margin == 0.7
