"""The rates output's freeze bound (quadlink/offboard/freeze.py rate_bound_xy, held_rate_stop_m): a roll/pitch rate
held through a freeze ramps the tilt, and the tilt it reached still accelerates the vehicle while the autopilot
turns it back after the resume. The bound keeps the whole stop (ramp, turn-back over the reaction lag, braking)
within the margin past the target. Before, only the acceleration held *on average* over the hold was judged, as
if it stopped at the resume: at lift-off (3.6 m to go, 7 deg tilt) it allowed 1.07 rad/s, whose stop is 5.5 m
against the 4.1 m of room (docs/history/flying-real-vehicles-sessions.md 11.4)."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.braking import held_rate_back_m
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
    st[9] = 6.0                                     # braking from 6 m/s: it does not turn round in the freeze
    assert gov.rate_bound_xy(0.3, -1.5, st, (3.6, 0.0), 2.08) == (0.3, -1.5)
    assert gov.n_rate_limited == 0


def _back_sim(v, a0, j, T, L, b, dt=1e-5):
    """held_rate_back_m integrated in time: the hold's ramp, the linear turn-back to level, then braking a backward
    speed at b; the way back from the farthest point."""
    x = x_far = 0.0
    for i in range(int(round(T / dt))):
        a = a0 + j * i * dt
        x, v = x + v * dt + 0.5 * a * dt * dt, v + a * dt
        x_far = max(x_far, x)
    a1 = a0 + j * T
    for i in range(int(round(L / dt))):
        a = a1 * (1.0 - i * dt / L)
        x, v = x + v * dt + 0.5 * a * dt * dt, v + a * dt
        x_far = max(x_far, x)
    if v >= 0.0:
        return 0.0
    while v < 0.0:
        x, v = x + v * dt + 0.5 * b * dt * dt, v + b * dt
    return x_far - x


@pytest.mark.parametrize("v,a0,j", [(2.0, -1.0, -9.8), (1.0, 0.0, -5.0), (3.0, -3.0, -10.0), (0.0, -2.0, -3.0),
                                    (5.0, -2.0, -5.0), (0.5, 1.0, -3.0)])
def test_way_back_of_a_held_braking_rate_is_the_integrated_one(v, a0, j):
    want = _back_sim(v, a0, j, 0.65, 0.34, 4.8)
    assert held_rate_back_m(v, a0, j, 0.65, 0.34, 4.8) == pytest.approx(want, abs=1e-3)


def test_a_braking_rate_that_would_carry_it_back_is_cut_to_the_margin():
    """A hard braking onset (pitching back at 1.5 rad/s) at 1.5 m/s, 2 m before the target: held for the freeze it
    stops the vehicle, turns it round and carries it ~1.5 m back (the tilt reached keeps pushing while it is turned
    back). The bound keeps the largest braking rate whose way back is the margin; the rate toward level is kept."""
    gov = _gov()
    st = [0.0] * 12
    st[6], st[9] = 3.0, 1.5                         # 3 m up, 1.5 m/s north, level, heading 0
    b = 2.08
    assert held_rate_back_m(1.5, 0.0, -G * 1.5, gov.T, gov.lag_xy_s, b) > 1.0
    p, q = gov.rate_bound_xy(0.2, -1.5, st, (2.0, 0.0), b)
    assert p == pytest.approx(0.2) and -1.5 < q < 0.0
    assert held_rate_back_m(1.5, 0.0, G * q, gov.T, gov.lag_xy_s, b) == pytest.approx(gov.margin_m, abs=1e-3)
    assert gov.n_rate_limited == 1
