"""The planar shaper's braking with a bounded-jerk onset and the hold limit on the acceleration toward the target only
(quadlink/control/jerkbrake.py; the rates output's freeze guard sets them, offboard/freeze.py apply). Closed forms of
the braking curve, the stop it plans integrated step by step, and the shaper's rest-to-rest motion: no overshoot of
the target, the braking onset's jerk within the bound, the rest-to-rest time of the ideal profile."""
from __future__ import annotations

import math

import pytest

from quadlink.control import jerkbrake
from quadlink.control.reference import PlanarShaper

B, J = 2.08, 10.0          # the rates output's worst-case braking while z moves [m/s^2], the jerk bound [m/s^3]


@pytest.mark.parametrize("d", [0.02, 0.3, 1.0, 5.0])
def test_braking_speed_closed_forms(d):
    # fully braking already (a0 = -b): the shaper's own curve
    assert jerkbrake.braking_speed(d, -B, B, J) == pytest.approx(math.sqrt(2.0 * B * d), rel=1e-12)
    # from a0 = 0, at rest after the ramp (t1 = b / j): v^2 / (2 b) + v t1 / 2 - b t1^2 / 24 = d
    t1 = B / J
    outer = -0.5 * B * t1 + math.sqrt(2.0 * B * d + B * B * t1 * t1 / 3.0)
    inner = (9.0 * J * d * d / 8.0) ** (1.0 / 3.0)   # at rest within the ramp: d = (2/3) v sqrt(2 v / j)
    want = outer if outer >= 0.5 * B * t1 else inner
    assert jerkbrake.braking_speed(d, 0.0, B, J) == pytest.approx(want, rel=1e-7)
    # an unbounded jerk is the constant-deceleration curve
    assert jerkbrake.braking_speed(d, 0.0, B, 1e9) == pytest.approx(math.sqrt(2.0 * B * d), rel=1e-4)


@pytest.mark.parametrize("d, a0", [(0.05, 0.0), (0.4, 0.0), (0.4, -1.0), (2.0, -0.3), (2.0, 0.7)])
def test_the_planned_stop_integrated_ends_at_the_point(d, a0):
    """From braking_speed(d) the profile (acceleration from min(a0, 0) down at j to -b, then -b) integrated in small
    steps comes to rest d ahead."""
    v = jerkbrake.braking_speed(d, a0, B, J)
    a, x, dt = min(a0, 0.0), 0.0, 1e-6
    while v > 0.0:
        a = max(a - J * dt, -B)
        x += v * dt + 0.5 * a * dt * dt
        v += a * dt
    assert x == pytest.approx(d, abs=2e-5)


def _fly(shaper, target, ab=B, n=3000):
    """(positions, toward-target accelerations, look-ahead distances) of the raw shaper over n ticks to (target, 0)."""
    xs, acc, dla = [], [], []
    for _ in range(n):
        dla.append(target - shaper.rx - shaper.vx * shaper.tau)
        shaper.step(target, 0.0, 4.0, ab)
        xs.append(shaper.rx)
        acc.append(shaper.ax)
    return xs, acc, dla


def test_off_is_the_shaper_bit_for_bit():
    a, b = PlanarShaper(2.0, 4.0, 0.004, smooth_s=0.3), PlanarShaper(2.0, 4.0, 0.004, smooth_s=0.3)
    for i in range(600):
        tx, ty, lim = (1.3, -0.4, 4.0 - 0.003 * i) if i < 400 else (-0.2, 0.5, 3.0)
        assert a.step(tx, ty, lim, B) == jerkbrake.step(b, tx, ty, lim, B)


@pytest.mark.parametrize("step_m", [0.3, 1.0, 3.0])
def test_rest_to_rest_no_overshoot_jerk_bound_and_time(step_m):
    """Accelerating at the hold limit a_h toward the target, then braking: the reference never passes the target, its
    toward-target acceleration falls below 0 by at most j per second outside the final linear part (l = b / k^2) and
    never below -b (the onset is planned: a curve that ignored it would need the final part to brake harder), and
    it is within 1 mm of the target no earlier than the ideal profile (a_h up to v, braking ramped at j to b, at rest
    exactly at the target) and no later than that plus the final linear part's exponential (v = k d, from l to 1 mm)
    and 0.1 s (the velocity lag)."""
    a_h, dt = 0.5, 0.004
    sh = PlanarShaper(2.0, 4.0, dt, smooth_s=0.0)
    sh.a_hold, sh.brake_jerk = a_h, J
    xs, acc, dla = _fly(sh, step_m)
    assert max(xs) <= step_m + 1e-9
    lin = B / sh.k ** 2
    drops = [(min(acc[i - 1], 0.0) - acc[i]) / dt for i in range(1, len(acc)) if acc[i] < 0.0 and dla[i] > lin]
    assert drops and max(drops) <= J * (1.0 + 1e-9)
    assert max(acc) <= a_h + 1e-12
    assert min(acc) >= -B * (1.0 + 1e-6)                 # never brakes harder than the curve counts on (planned onset)
    # the ideal: the peak speed v with v^2 / (2 a_h) + stop(v) = step, then t = v / a_h + the stop's duration
    lo, hi = 0.0, 2.0
    for _ in range(60):
        v = 0.5 * (lo + hi)
        lo, hi = (v, hi) if v * v / (2.0 * a_h) + jerkbrake.stop_distance(v, 0.0, B, J) <= step_m else (lo, v)
    t1 = B / J
    t_stop = t1 + (v - 0.5 * B * t1) / B if v >= 0.5 * B * t1 else math.sqrt(2.0 * v / J)
    t_ideal = v / a_h + t_stop
    t_ref = next(i for i, x in enumerate(xs) if abs(x - step_m) <= 1e-3) * dt
    tail = math.log(lin / 1e-3) / sh.k                  # the final linear part: v = k d from d = l down to 1 mm
    assert t_ideal <= t_ref <= t_ideal + tail + 0.1, (t_ref, t_ideal, tail)


def test_the_hold_limit_alone_no_longer_sets_the_braking():
    """a_hold caps the acceleration toward the target only: the braking still reaches b (before, the guard's limit in
    a_max was also the braking curve's deceleration: the reference crept in at ~0.4 m/s^2)."""
    sh = PlanarShaper(2.0, 4.0, 0.004, smooth_s=0.0)
    sh.a_hold = 0.4
    _, acc, _ = _fly(sh, 2.0)
    assert max(acc) <= 0.4 + 1e-12 and min(acc) <= -0.95 * B


def _rates_mid_approach():
    """tests/test_freeze_approach.py's state (0.3 m short of a 0.52 m move at 0.52 m/s, z still climbing), rates output."""
    from quadlink.control.controller import SMCController
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.offboard.brakeonset import OnsetGovernor
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="rates")
    ctl.start([0.0] * 12, (0.52, 0.0, 0.78), 0.0)
    gov = OnsetGovernor(ctl, brake_jerk_m_s3=J, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0))
    sxy, sz = ctl.shape_xy, ctl.shape_z
    sxy.rx, sxy.vx = 0.22, 0.52
    sz.r, sz.v = 0.37, 0.94
    return ctl, gov


def test_the_rates_guard_limits_the_acceleration_toward_the_target_not_the_braking():
    """OnsetGovernor (offboard/brakeonset.py): where FreezeGovernor puts the rates output's hold limit into a_max (the
    braking curve's deceleration too), a_max stays nominal and the limit is the shaper's a_hold; the braking onset is
    jerk-bounded; a recovery brakes as before (both off)."""
    from quadlink.offboard.freeze import A_FLOOR_M_S2, accel_limit
    ctl, gov = _rates_mid_approach()
    sxy = ctl.shape_xy
    gov.apply(ctl)
    a = accel_limit(0.30, 0.52, gov.T, gov.lag_xy_s, gov.xy_braking(ctl), gov.margin_m)
    assert 0.0 < a < gov.xy0
    assert sxy.a_max == gov.xy0 and sxy.a_hold == pytest.approx(max(a, A_FLOOR_M_S2)) and sxy.brake_jerk == J
    sxy.step(0.52, 0.0, None, ctl.budget_worst)
    assert sxy.ax == pytest.approx(max(a, A_FLOOR_M_S2), rel=1e-6)     # accelerates at exactly the hold limit
    gov.recovering = True
    gov.apply(ctl)
    assert sxy.a_hold is None and sxy.brake_jerk is None


def test_the_g9s_climb_on_the_rates_output_settles_within_the_criterion(tmp_path):
    """Lockstep, real processes: PX4 rates NED (0.34, -0.60, -9.24) @ -60 (G9S's long climb with a short sideways move).
    With the hold limit as the braking curve's deceleration the y reference crept in on a 0.41 m/s^2 curve: 1.74 x
    offline at e731413 (docs/flying-real-vehicles.md 11, LONG14); braking at once at 2.08 m/s^2 overshot 5.4 % (2.52 x),
    a 10 m/s^3 onset 4.1 % (2.39 x); with the 3 m/s^3 onset 1.59 x, 0.41 %."""
    from testkit import flightmatrix as fm
    o = fm.judge(fm.run_case(fm.Case("px4", "rates", "0.34,-0.60,-9.24@-60", fly_args=("--no-plots",)), tmp_path / "f"))
    assert o.ok, f"{o.failures}\n{o.log_tail}"
    r = fm.row(o)
    assert r["y_ratio"] <= 1.6 and r["y_os"] <= 1.0, (r["y_ratio"], r["y_os"])
