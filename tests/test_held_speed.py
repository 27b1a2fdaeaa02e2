"""The speed a held tilt rate takes off beyond the plan's braking (quadlink/offboard/heldspeed.py) and the rates
output's bound on it (heldrates._speed_rate_bound, `fly --freeze-speed-bound`): the closed forms against a time
integration, their mirror symmetry, the plan's own range costing nothing, the model against the flight it was
found on, and the bound cutting a braking rate only where the path climbs."""
from __future__ import annotations

import math
import random

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.braking import held_rate_back_m
from quadlink.offboard.freeze import FreezeGovernor
from quadlink.offboard.heldspeed import held_rate_excess, held_rate_lag_m

G = 9.81
CAP = math.atan(math.sqrt(2.0) * math.tan(math.radians(45.0)))


def _sim(th0, w, T, L, b, hi, cap, n=10000):
    """(e, dv) by midpoint integration in time: a = g tan(clip(th0 + w t)) in the hold, a_T (1 - s / L) in the
    turn-back; the excess beyond [-b, hi] integrated once (dv) and twice (e)."""
    dt = (T + L) / n
    aT = G * math.tan(min(max(th0 + w * T, -cap), cap))
    e = dv = 0.0
    for i in range(n):
        t = (i + 0.5) * dt
        a = G * math.tan(min(max(th0 + w * t, -cap), cap)) if t < T else aT * (1.0 - (t - T) / L)
        x = a - min(max(a, -b), hi)
        e, dv = e + (dv + 0.5 * x * dt) * dt, dv + x * dt
    return e, dv


def test_closed_forms_match_a_time_integration():
    rng = random.Random(20261217)
    for _ in range(40):
        th0, w = rng.uniform(-0.9, 0.9), rng.uniform(-3.0, 3.0)
        T, L = rng.uniform(0.1, 1.0), rng.uniform(0.05, 0.5)
        b, hi, cap = rng.uniform(0.5, 5.0), rng.uniform(0.5, 6.0), rng.uniform(0.6, 1.2)
        e, dv = held_rate_excess(th0, w, T, L, G, b, hi, cap)
        e_s, dv_s = _sim(th0, w, T, L, b, hi, cap)
        assert e == pytest.approx(e_s, abs=2e-3) and dv == pytest.approx(dv_s, abs=2e-3)


def test_constant_tilt_beyond_the_braking_by_hand():
    # w = 0, a tilt braking at 5.66 m/s^2 against the plan's 2.08: excess x0 = a0 + b through the hold, then the
    # turn-back's linear ramp from a0 until it is back at -b (s_b = L (1 - b / |a0|))
    th0, T, L, b = -math.radians(30.0), 0.65, 0.3, 2.08
    a0 = G * math.tan(th0)
    x0 = a0 + b
    sb = L * (1.0 - b / -a0)
    d1 = x0 * sb - a0 * sb * sb / (2 * L)
    e_want = x0 * T * T / 2 + x0 * T * L + x0 * sb * sb / 2 - a0 * sb ** 3 / (6 * L) + d1 * (L - sb)
    e, dv = held_rate_excess(th0, 0.0, T, L, G, b, 6.0, CAP)
    assert dv == pytest.approx(x0 * T + d1, rel=1e-9)
    assert e == pytest.approx(e_want, rel=1e-6)
    assert held_rate_lag_m(th0, 0.0, T, L, G, b, 6.0, CAP, b) == pytest.approx(-e + dv * dv / (2 * b), rel=1e-6)


def test_the_plans_own_range_costs_nothing_and_the_mirror_is_the_negative():
    # a rate whose tilt stays within [-atan(b / g), atan(hi / g)] over the hold: no excess at all
    assert held_rate_excess(0.0, -0.2, 0.65, 0.3, G, 2.08, 3.0, CAP) == (0.0, 0.0)
    assert held_rate_excess(0.1, 0.1, 0.65, 0.3, G, 2.08, 3.0, CAP) == (0.0, 0.0)
    for th0, w in ((0.05, -1.6), (-0.3, 0.4), (0.2, 2.5), (-0.9, -0.1)):
        e, dv = held_rate_excess(th0, w, 0.65, 0.3, G, 2.08, 3.5, CAP)
        em, dvm = held_rate_excess(-th0, -w, 0.65, 0.3, G, 3.5, 2.08, CAP)
        assert (em, dvm) == (pytest.approx(-e, abs=1e-12), pytest.approx(-dv, abs=1e-12))
    # more braking rate, more speed taken off (what the bisection relies on)
    lags = [held_rate_lag_m(0.05, w, 0.65, 0.3, G, 2.08, 3.0, CAP, 2.08) for w in (0.0, -0.3, -0.6, -1.0, -1.6)]
    assert lags[0] == 0.0 and all(b2 >= a2 for a2, b2 in zip(lags, lags[1:])) and lags[-1] > lags[-2] > lags[-3] > 0


def test_the_model_takes_off_the_speed_the_flight_lost():
    # session 15's trace (ArduPilot rates (10, -10, -10), --xy-predictor 2.5, vfreeze 0.6 @ 0.4): at the freeze
    # theta 2.7, phi -3.3 deg, q -1.06, p 1.21 rad/s, heading 0, the target along (1, 1); in the 0.6 s the x/y speed
    # went 5.10 -> 2.59 m/s. The total (b = hi -> 0) the model gives: 2.81 m/s, the autopilot's rate response lag
    # the difference
    u = math.sqrt(0.5)
    th0 = math.atan((math.tan(math.radians(2.7)) + math.tan(math.radians(3.3))) * u)
    w = (-1.06 - 1.21) * u
    _, dv = held_rate_excess(th0, w, 0.6, 0.0, G, 1e-12, 1e-12, CAP)
    assert -dv == pytest.approx(5.10 - 2.59, rel=0.15)


def _gov(climb_m_s):
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="rates")
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.295, tilt_max_rad=math.radians(35.0),
                         speed_bound=True)
    ctl.target = (10.0, 10.0, 10.0)
    # the reference at the braking onset: 3.5 m/s along (1, 1), climbing at climb_m_s
    ctl.position_ref = (4.0, 3.5, 0.0, 4.0, 3.5, 0.0, 5.0, climb_m_s, 0.0)
    return gov


def _state():
    st = [0.0] * 12
    st[0], st[2] = math.radians(-3.3), math.radians(2.7)
    st[6], st[7] = 5.0, 5.2
    st[8], st[9], st[10], st[11] = 4.0, 3.57, 4.0, 3.64
    return st


def test_a_braking_rate_is_cut_where_the_path_climbs_not_where_it_is_level():
    gov = _gov(5.2)
    st = _state()
    p, q = gov._speed_rate_bound(1.21, -1.06, st, (10.0, 10.0), 2.08)
    u = math.sqrt(0.5)
    w = q * u - p * u
    assert -1.6 < w < 0.0 and gov.n_speed_limited == 1
    # the rate left is the largest braking one whose lag through the climb's share stays within the margin
    vr = math.sqrt(2 * 3.5 ** 2 + 5.2 ** 2)
    kk = math.sqrt(1.0 - (2 * 3.5 * u / vr) ** 2)
    th0 = math.atan((math.tan(st[2]) + math.tan(-st[0])) * u)
    dv0 = ((3.57 - 3.5) + (3.64 - 3.5)) * u       # the vehicle against its reference, along (1, 1)
    lag = kk * held_rate_lag_m(th0, w, gov.T, gov.lag_xy_s, G, 2.08, max(gov._ctl.shape_xy.a_max, 2.08), CAP, 2.08,
                               0.0, dv0)
    assert lag == pytest.approx(gov.margin_m, abs=0.01)
    # a vehicle 1.5 m/s faster than its braking reference (a recovery restarted too fast) may take off more
    gov = _gov(5.2)
    gov._ctl.position_ref = (4.0, 2.0, 0.0, 4.0, 2.0, 0.0, 5.0, 5.2, 0.0)
    p2, q2 = gov._speed_rate_bound(1.21, -1.06, st, (10.0, 10.0), 2.08)
    assert q2 * u - p2 * u < w
    # the same held rate on a level path (the reference not climbing, z at its target): a lag along the path
    gov = _gov(0.0)
    gov._ctl.target = (10.0, 10.0, 5.0)
    assert gov._speed_rate_bound(1.21, -1.06, st, (10.0, 10.0), 2.08) == (1.21, -1.06)
    # a rate toward the target is not this bound's (the stop bound's), nor is anything with the switch off
    gov = _gov(5.2)
    assert gov._speed_rate_bound(-0.5, 0.5, st, (10.0, 10.0), 2.08) == (-0.5, 0.5)
    assert gov.n_speed_limited == 0
    on = gov.rate_bound_xy(1.21, -1.06, st, (10.0, 10.0), 2.08)
    off = _gov(5.2)
    off.speed_bound = False
    assert off.rate_bound_xy(1.21, -1.06, st, (10.0, 10.0), 2.08) != on and off.n_speed_limited == 0
    assert gov.n_speed_limited == 1


def test_a_braking_tilt_is_judged_at_the_vertical_force_held():
    # braking a climb holds ~0.5 g: a tilt decelerates x/y at (g + az_sent) tan(tilt), and the way back of a held
    # braking rate is that much shorter (session 16: ArduPilot rates (3, -2, -4), vfreeze 0.6 @ 0.35, after the resume)
    st = [0.0] * 12
    st[2] = -math.radians(15.0)                     # pitched back (braking), heading 0, target north
    st[6], st[9] = 3.0, 2.2
    target, b = (2.0, 0.0), 2.08

    def gov(on, az):
        g = _gov(0.0)
        g.speed_bound, g._az_sent = on, az
        g._ctl.target = (2.0, 0.0, 3.0)
        g._ctl.position_ref = (0.0, 2.2, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0)   # a level path: no lag bound
        return g
    off = gov(False, -0.5 * G).rate_bound_xy(0.0, -2.0, st, target, b)
    on_g = gov(True, -0.5 * G)
    on = on_g.rate_bound_xy(0.0, -2.0, st, target, b)
    assert off[1] > on[1] > -2.0                    # cut either way, less with the force held
    gb = 0.5 * G
    # the hold at 0.5 g, the turn-back after the resume at g (twice the end-of-hold braking)
    back = held_rate_back_m(2.2, gb * math.tan(st[2]), gb * (1 + math.tan(st[2]) ** 2) * on[1], on_g.T,
                            on_g.lag_xy_s, b, 2.0)
    assert back == pytest.approx(on_g.margin_m, abs=0.01)
    # a lift-off (more than g held) or hover: the same bound as before
    for az in (0.0, 3.0):
        assert gov(True, az).rate_bound_xy(0.0, -2.0, st, target, b) == gov(False, az).rate_bound_xy(0.0, -2.0, st,
                                                                                                      target, b)


def test_the_speed_bound_counts_the_vertical_force_held():
    # braking a climb at half the weight: the held tilt takes off half the speed in the hold (the turn-back after the
    # resume at g): the braking rate left is the one whose lag at those forces is the margin, more than at hover's
    st = _state()
    u = math.sqrt(0.5)
    hover = _gov(5.2)
    ph, qh = hover._speed_rate_bound(1.21, -1.06, st, (10.0, 10.0), 2.08)
    half = _gov(5.2)
    half._az_sent = -0.5 * G
    p, q = half._speed_rate_bound(1.21, -1.06, st, (10.0, 10.0), 2.08)
    w, wh = q * u - p * u, qh * u - ph * u
    assert w < wh < 0.0
    vr = math.sqrt(2 * 3.5 ** 2 + 5.2 ** 2)
    kk = math.sqrt(1.0 - (2 * 3.5 * u / vr) ** 2)
    th0 = math.atan((math.tan(st[2]) + math.tan(-st[0])) * u)
    dv0 = ((3.57 - 3.5) + (3.64 - 3.5)) * u
    hi = max(half._ctl.shape_xy.a_max, 2.08)
    lag = kk * held_rate_lag_m(th0, w, half.T, half.lag_xy_s, 0.5 * G, 2.08, hi, CAP, 2.08, 0.0, dv0, G)
    assert lag == pytest.approx(half.margin_m, abs=0.01)


def test_not_through_rotorpys_torque_inversion():
    # a held command there is a held torque (lift_force_held False): the bound stays off
    gov = _gov(5.2)
    gov.lift_force_held = False
    assert gov._speed_rate_bound(1.21, -1.06, _state(), (10.0, 10.0), 2.08) == (1.21, -1.06)
    assert gov.n_speed_limited == 0
