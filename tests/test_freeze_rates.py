"""The rates output's freeze bound (quadlink/offboard/freeze.py rate_bound_xy, held_rate_stop_m): a roll/pitch rate
held through a freeze ramps the tilt, and the tilt it reached still accelerates the vehicle while the autopilot
turns it back after the resume. The bound keeps the whole stop (ramp, turn-back over the reaction lag, braking)
within the margin past the target. Before, only the acceleration held *on average* over the hold was judged, as
if it stopped at the resume: at lift-off (3.6 m to go, 7 deg tilt) it allowed 1.07 rad/s, whose stop is 5.5 m
against the 4.1 m of room (docs/flying-real-vehicles.md 11.4)."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor, held_rate_stop_m

AF = load_airframe()
G = 9.81


def _gov(lag_s=0.32):
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="rates")
    return FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=lag_s, tilt_max_rad=math.radians(35.0))


def test_stop_distance_closed_forms():
    # no jerk, no reaction lag: hold a0 for T, then brake at b from v + a0 T
    v, a0, T, b = 1.0, 2.0, 0.5, 3.0
    u = v + a0 * T
    assert held_rate_stop_m(v, a0, 0.0, T, 0.0, b) == pytest.approx(v * T + 0.5 * a0 * T * T + u * u / (2 * b))
    # a pure jerk from rest: x = j T^3 / 6, v = j T^2 / 2, a = j T through the lag's linear turn to -b
    j, L = 4.0, 0.3
    x1, v1, a1 = j * T ** 3 / 6, j * T * T / 2, j * T
    v2 = v1 + 0.5 * (a1 - b) * L
    want = x1 + v1 * L + L * L * (a1 / 3 - b / 6) + v2 * v2 / (2 * b)
    assert held_rate_stop_m(0.0, 0.0, j, T, L, b) == pytest.approx(want)
    # the stop grows with the held rate (what the bisection relies on)
    ds = [held_rate_stop_m(0.5, 1.0, G * w, T, L, b) for w in (0.0, 0.2, 0.5, 1.0, 2.0)]
    assert all(b2 > a2 for a2, b2 in zip(ds, ds[1:]))


def test_lift_off_pitch_rate_is_cut_to_what_stops_within_the_margin():
    gov = _gov()
    st = [0.0] * 12
    st[2] = math.radians(7.0)                       # pitched 7 deg toward the target (heading 0, target north)
    st[6] = 0.05                                    # just off the ground, at rest
    target, b = (3.6, 0.0), 2.08
    p, q = gov.rate_bound_xy(0.0, 1.1, st, target, b)
    assert 0.0 < q < 1.0 and p == pytest.approx(0.0, abs=1e-12)
    a0, sec2 = G * math.tan(st[2]), 1.0 + math.tan(st[2]) ** 2
    stop = held_rate_stop_m(0.0, a0, G * sec2 * q, gov.T, gov.lag_xy_s, b)
    assert stop <= 3.6 + gov.margin_m + 1e-6
    assert stop > 3.6 + gov.margin_m - 0.05         # the largest such rate, not just any
    assert gov.n_rate_limited == 1


def test_rates_that_stop_in_time_or_turn_away_pass_unchanged():
    gov = _gov()
    st = [0.0] * 12
    st[6] = 2.0
    assert gov.rate_bound_xy(0.0, 0.2, st, (3.6, 0.0), 2.08) == (0.0, 0.2)     # a slow ramp far from the target
    assert gov.rate_bound_xy(0.3, -1.5, st, (3.6, 0.0), 2.08) == (0.3, -1.5)   # braking: left to rate_bound
    assert gov.n_rate_limited == 0
