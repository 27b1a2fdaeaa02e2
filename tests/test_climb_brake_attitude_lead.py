"""Session 7 reference fields (docs/control.md 11.3, "Session 7"): the climb's own braking deceleration and the
attitude command's lead for the feedforward's tilt.

* accel_max_z_brake_climb_m_s2: the vertical reference brakes a climb at this deceleration and still starts a descent
  at accel_max_z_down_m_s2 (one limit before); its climb is the bang-bang profile of those two accelerations (closed
  form); it never passes its target; the x/y reference's braking plan counts on the thrust of *that* braking, so it
  never plans on more than a later budget gives (the no-overshoot condition of docs/control.md 4).
* brake_climb_margin_fraction: with an observer law the braking is that share of the estimated up-margin
  kappa_hat f_max - g, at most g - brake_climb_collective_fraction x kappa_hat f_max (the braking's collective keeps
  that share of the vehicle's thrust), between the down limit and the field above, held while the climb brakes.
* attitude_lead_s: the command filter fed c + lambda c'_ff tracks a ramp with the lag 2 zeta / wn - lambda (closed form
  of the critically damped filter); the lead is 0 where the collective is low (fade) and when the references ask no
  tilt (a vertical step flies bit-identically); the vehicle follows its x/y reference with less lag.
* z_lag_priority_deadband_m_s: the z lag priority acts on min(s8 + s0, 0) (closed form); with the lead it gives the
  nominal step its x back.
* batch == scalar with per-vehicle values; all default 0 (off); validated.
"""

from pathlib import Path
import math

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control import budget as budgets, feedforward
from quadlink.control.reference import CommandFilter, StepShaper
from quadlink.core.ops import SCALAR
from quadlink.core.params import Gains, ParamError, load_airframe, load_gains
from quadlink.sim.closedloop import simulate

AF = load_airframe()
# S6, robust.toml until session 9 (bench/gains_front/S6.toml, verbatim): the base these tests were built on
ROBUST = load_gains(Path(__file__).resolve().parents[1] / "bench" / "gains_front" / "S6.toml")
HEAVY = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.3})
FIELDS = ("accel_max_z_brake_climb_m_s2", "brake_climb_margin_fraction", "brake_climb_collective_fraction",
          "attitude_lead_s", "z_lag_priority_deadband_m_s")
LIGHT = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 0.75})
DT = 1 / 250
SMOOTHED = type("Shaper", (), {"smooth_x": object()})()     # a stand-in x/y shaper with its jerk filter on


def test_fields_are_off_by_default_and_validated():
    for name in FIELDS:
        assert Gains.__dataclass_fields__[name].default == 0.0
        assert getattr(load_gains("paper"), name) == 0.0 and getattr(ROBUST, name) == 0.0
    for name, bad in (("accel_max_z_brake_climb_m_s2", -1.0), ("accel_max_z_brake_climb_m_s2", float("nan")),
                      ("brake_climb_margin_fraction", 1.5), ("brake_climb_collective_fraction", 1.0),
                      ("attitude_lead_s", -0.01), ("attitude_lead_s", 2.0), ("z_lag_priority_deadband_m_s", -0.1)):
        with pytest.raises(ParamError, match=name):
            ROBUST.replace(**{name: bad})


def _shape(target, a_bc, n=2500):
    sh = StepShaper(14.0, 9.0, DT, a_max_neg=4.7, smooth_s=0.0, gain_1_s=12.0, a_brake_climb=a_bc)
    sh.reset(0.0)
    return np.array([sh.step(target) for _ in range(n)])


@pytest.mark.parametrize("depth", [10.0, 30.0])
def test_climb_brakes_at_its_own_limit_and_a_descent_starts_at_the_down_limit(depth):
    up, down = _shape(depth, 6.5), _shape(-depth, 6.5)
    assert up[:, 2].min() == pytest.approx(-6.5, abs=1e-9) and up[:, 0].max() <= depth + 1e-9
    assert down[:, 2].min() == pytest.approx(-4.7, abs=1e-9) and down[:, 0].min() >= -depth - 1e-9
    # the climb is the bang-bang profile of (9, 6.5): it reaches 99 % of the step when the time-optimal stop at
    # deceleration 6.5 is 1 % short (the shaper's look-ahead and final linear region cost a few ticks); braking at the
    # down limit 4.7 (one limit, as before) would be ~0.2 s later on 10 m
    a1, a2 = 9.0, 6.5
    v = min(math.sqrt(2 * depth * a1 * a2 / (a1 + a2)), 14.0)
    t_arrive = v / a1 + v / a2 + (depth - v * v / (2 * a1) - v * v / (2 * a2)) / v
    t99 = t_arrive - math.sqrt(2 * 0.01 * depth / a2)
    got = np.argmax(up[:, 0] >= 0.99 * depth) * DT
    assert abs(got - t99) < 0.05, (got, t99)


def test_step_shaper_float_path_is_bit_identical_with_a_climb_limit():
    class Generic(SCALAR):
        pass

    rng = np.random.default_rng(7)
    fast = StepShaper(9.0, 8.0, DT, a_max_neg=5.0, a_brake_descent=6.0, a_brake_climb=7.0)
    slow = StepShaper(9.0, 8.0, DT, ops=Generic, a_max_neg=5.0, a_brake_descent=6.0, a_brake_climb=7.0)
    for sh in (fast, slow):
        sh.hold_brake_up()
        sh.reset(0.3)
    tgt = 0.0
    for i in range(2000):
        if i % 250 == 0:
            tgt = float(rng.uniform(-20, 20))
        assert fast.step(tgt) == slow.step(tgt)


def _spy_budget(monkeypatch, g, target, duration_s=4.0):
    seen, real = [], budgets.observer_budget

    def spy(ctl, tz, fz_r, f_max, *a):
        out = real(ctl, tz, fz_r, f_max, *a)
        seen.append((float(ctl.shape_z.v), float(tz - ctl.shape_z.r), *out))
        return out
    monkeypatch.setattr(budgets, "observer_budget", spy)
    res = simulate(AF, g, target, duration_s)
    return res, np.array(seen)


@pytest.mark.parametrize("target", [(10.0, 10.0, 10.0), (4.0, -3.0, 6.0)])
def test_xy_braking_plan_counts_on_the_climbs_braking_thrust(target, monkeypatch):
    """The worst-case plan (no after-z plan): while z moves, the x/y braking curve may count on a_brake only if every
    later budget gives it (up to the estimates' drift: kappa_hat and |d_hat| move the envelope by ~2 %). A climb braking
    at 6.5 m/s^2 leaves g - 6.5 of vertical specific force; a plan that still used the down limit 4.7 for its worst
    case would count on ~50 % more tilt than that braking gives (the test fails)."""
    g = ROBUST.replace(accel_max_z_brake_climb_m_s2=6.5, xy_brake_after_z_fraction=0.0, xy_brake_vehicle_z_factor=0.0,
                       z_lag_priority_1_s=0.0)
    res, seen = _spy_budget(monkeypatch, g, target)
    vz, ez, budget, a_brake = seen.T
    moving = (np.abs(vz) > 1e-3) | (np.abs(ez) > 1e-3)
    later_min = np.minimum.accumulate(budget[::-1])[::-1]
    idx = np.nonzero(moving)[0]
    assert idx.size > 200
    assert np.all(a_brake[idx] <= 1.04 * later_min[idx])
    for ax, c in zip("xyz", target):                       # and the vehicle does not pass its target (<= 1 %)
        assert (np.sign(c) * res.col(ax)).max() <= abs(c) * 1.01


def test_nominal_climb_settles_sooner_with_a_harder_climb_brake():
    """[10, 10, 10]: S6 brakes its climb at 4.7 m/s^2 (z 2.32 s = 1.33x the bang-bang bound); braking the climb at
    5.5 while descents still start at 4.7 takes z inside 1.3x (2.27 s) without x/y overshoot."""
    base = simulate(AF, ROBUST, (10.0, 10.0, 10.0), 8.0)
    fast = simulate(AF, ROBUST.replace(accel_max_z_brake_climb_m_s2=5.5), (10.0, 10.0, 10.0), 8.0)

    def settle(r, ax, d=10.0):
        out = np.nonzero(np.abs(r.col(ax) - d) > 0.02 * d)[0]
        return r.col("t")[out[-1] + 1]
    assert settle(base, "z") > 2.3 and settle(fast, "z") < 2.27
    for ax in "xyz":
        assert fast.col(ax).max() <= 10.0 * 1.01


def _climb_brake_seen(monkeypatch, af, g):
    seen, real = [], budgets.brake_climb_share

    def spy(ctl, f_max):
        real(ctl, f_max)
        seen.append((float(ctl.brake_climb), float(ctl.shape_z.v), float(ctl.shape_z.a), float(f_max)))
    monkeypatch.setattr(budgets, "brake_climb_share", spy)
    simulate(af, g, (0.0, 0.0, 10.0), 4.0)
    return np.array(seen)


def test_climb_brake_share_follows_the_estimated_margin_and_is_held_while_braking(monkeypatch):
    g = ROBUST.replace(accel_max_z_brake_climb_m_s2=7.0, brake_climb_margin_fraction=0.555,
                       brake_climb_collective_fraction=0.2)
    a_dn, gz = g.accel_max_z_down_m_s2, AF.gravity_m_s2
    for af in (AF, HEAVY, LIGHT):
        s = _climb_brake_seen(monkeypatch, af, g)
        bc, v, a, f_hat = s.T
        braking = (v > 0) & (a < 0)
        first = int(np.argmax(braking))
        assert braking.sum() > 100
        # held: the deceleration of the whole braking is the one of its first tick ...
        assert np.all(bc[braking] == bc[first])
        # ... which is the closed form of the estimates then: the share of the margin, at most g - 0.2 f_hat,
        # between the down limit and the field
        f = f_hat[first - 1]
        assert bc[first] == pytest.approx(min(max(min(0.555 * (f - gz), gz - 0.2 * f), a_dn), 7.0), rel=1e-12)
    # the nominal vehicle (kappa_hat ~ 1) brakes at ~0.555 (f_max - g) = 5.5; a vehicle 30 % heavier has a margin
    # 0.555 x (19.7 / 1.3 - 9.8) = 2.97 < 4.7, and one 25 % lighter would brake at 9.81 - 0.2 x 26.3 = 4.55 < 4.7 (its
    # collective share kept): both keep the down limit; without the collective bound the light one brakes at 7
    f_max = AF.thrust_max_N / AF.mass_kg
    assert _climb_brake_seen(monkeypatch, AF, g)[-1, 0] == pytest.approx(0.555 * (f_max - gz), rel=0.03)
    assert _climb_brake_seen(monkeypatch, HEAVY, g)[-1, 0] == a_dn
    assert _climb_brake_seen(monkeypatch, LIGHT, g)[-1, 0] == a_dn
    no_c = g.replace(brake_climb_collective_fraction=0.0)
    assert _climb_brake_seen(monkeypatch, LIGHT, no_c)[-1, 0] == 7.0


def test_attitude_lead_removes_the_command_filters_ramp_lag():
    """Closed form: a critically damped filter (wn, zeta 1) lags a ramp c = w t by 2/wn; fed c + lambda c'_ff
    through feedforward.tilt_lead (c_ff: the tilt of the reference's acceleration ramp), the lag is 2/wn - lambda."""
    wn = 16.0

    class Ctl:
        ops, dt = SCALAR, DT
        shape_xy = SMOOTHED

    for lam in (0.0, 0.06, 0.125):
        ctl = Ctl()
        ctl.c = type("C", (), {"gravity_m_s2": AF.gravity_m_s2})()
        feedforward.setup(ctl, ROBUST.replace(attitude_lead_s=lam))
        filt = CommandFilter(wn, 1.0, DT)
        cmd, out = [], []
        for k in range(1000):
            ax = 0.002 * k                                   # a ramp of the reference's acceleration: 0.5 m/s^3
            th = math.atan2(ax, AF.gravity_m_s2)
            _, th_led = feedforward.tilt_lead(ctl, 0.0, th, ax, 0.0, 0.0, 1.0, 0.0)
            cmd.append(th)
            out.append(filt.step(th_led)[0])
        cmd, out = np.array(cmd), np.array(out)
        k = 800                                              # steady state: out(k) = cmd(k - lag / dt)
        lag = (k - np.interp(out[k], cmd, np.arange(1000))) * DT
        assert lag == pytest.approx(2.0 / wn - lam, abs=0.006), lam


def test_attitude_lead_fades_out_at_low_collective_and_keeps_the_tilt_cone():
    class Ctl:
        ops, dt = SCALAR, DT
        shape_xy = SMOOTHED
    ctl = Ctl()
    ctl.c = type("C", (), {"gravity_m_s2": 9.81})()
    feedforward.setup(ctl, ROBUST.replace(attitude_lead_s=0.1))
    for azr, share in ((-4.7, 0.0), (-1.962, 0.0), (-0.981, 0.5), (0.0, 1.0), (5.0, 1.0)):
        ctl.ff_tilt_prev = None
        feedforward.tilt_lead(ctl, 0.0, 0.0, 1.0, 0.0, azr, 1.0, 0.0)
        th0 = ctl.ff_tilt_prev[1]
        _, th = feedforward.tilt_lead(ctl, 0.0, 0.0, 1.01, 0.0, azr, 1.0, 0.0)
        rate = (ctl.ff_tilt_prev[1] - th0) / DT
        assert th == pytest.approx(0.1 * share * rate, rel=1e-9, abs=1e-15), azr
    ctl.ff_tilt_prev = (0.0, -1.0)                           # a huge rate: the led command stays inside the cone
    _, th = feedforward.tilt_lead(ctl, 0.0, 0.5, 3.0, 0.0, 0.0, 1.0, 0.0)
    assert th == pytest.approx(math.radians(ROBUST.tilt_max_deg))


def test_attitude_lead_changes_nothing_when_the_references_ask_no_tilt_or_are_not_smoothed():
    a = simulate(AF, ROBUST, (0.0, 0.0, 8.0), 3.0).log
    b = simulate(AF, ROBUST.replace(attitude_lead_s=0.1), (0.0, 0.0, 8.0), 3.0).log
    assert np.array_equal(a, b)
    raw = ROBUST.replace(jerk_filter_s=0.0, tilt_z_lead_s=0.0)          # no jerk filter: the lead is off
    assert np.array_equal(simulate(AF, raw, (3.0, -2.0, 4.0), 2.0).log,
                          simulate(AF, raw.replace(attitude_lead_s=0.1), (3.0, -2.0, 4.0), 2.0).log)


def test_vehicle_follows_its_xy_reference_with_less_lag():
    """[10, 10, 10] without the feedback delay: the x lag behind the shaped reference at 1 m (the climb, collective
    above hover: the lead at full weight) drops from ~0.03 s to under 0.012 s with attitude_lead_s 0.06."""
    def lag(g):
        r = simulate(AF, g, (10.0, 10.0, 10.0), 2.0)
        t, x, xr = r.col("t"), r.col("x"), r.col("xr")
        return t[np.argmax(x >= 1.0)] - t[np.argmax(xr >= 1.0)]
    g0 = ROBUST.replace(xy_feedback_delay_s=0.0)
    assert lag(g0) > 0.025 and lag(g0.replace(attitude_lead_s=0.06)) < 0.012


@pytest.mark.slow            # > ~2 s of CPU: make test, not make check
def test_batch_equals_scalar_with_per_vehicle_climb_brakes_and_leads():
    gs = [ROBUST,
          ROBUST.replace(accel_max_z_brake_climb_m_s2=6.0, brake_climb_margin_fraction=0.555, attitude_lead_s=0.06,
                         brake_climb_collective_fraction=0.2, xy_feedback_delay_s=0.08),
          ROBUST.replace(accel_max_z_brake_climb_m_s2=5.5, attitude_lead_s=0.1, z_lag_priority_deadband_m_s=0.3)]
    assert_batch_equals_scalar([AF, HEAVY, AF], gs, (4.0, -2.0, 7.0), 4.0, what="climb: ")
    assert_batch_equals_scalar([HEAVY, AF, AF], gs, (-3.0, 5.0, -6.0), 4.0, what="descent: ")


def test_z_lag_priority_deadband_closed_form():
    """budget.lag_s8: s8 itself when off; min(s8 + s0, 0) with a deadband s0 (per vehicle in a batch)."""
    class Ctl:
        ops = SCALAR
    ctl = Ctl()
    for s8 in (-5.0, -0.31, -0.3, -0.1, 0.0, 0.4):
        ctl.s = (0.0, 0.0, 0.0, s8, 0.0, 0.0)
        assert budgets.lag_s8(ctl, ROBUST) == s8
        assert budgets.lag_s8(ctl, ROBUST.replace(z_lag_priority_deadband_m_s=0.3)) == pytest.approx(min(s8 + 0.3, 0.0))
    from quadlink.core.ops import ARRAY
    ctl.ops, ctl.s = ARRAY, (0.0, 0.0, 0.0, np.array([-2.0, -2.0, 0.5]), 0.0, 0.0)
    g = type("G", (), {"z_lag_priority_deadband_m_s": np.array([0.0, 0.5, 0.5])})()
    assert np.allclose(budgets.lag_s8(ctl, g), [-2.0, -1.5, 0.0])


def test_z_lag_priority_deadband_keeps_the_nominal_x_budget():
    """With the lead the nominal vehicle lags its full-thrust climb by a few tenths of a m/s; S6's priority (10.2/s)
    then cuts its x/y budget and the lead's x gain is gone. A 0.3 m/s deadband gives it back: [10, 10, 10] x settles
    >= 0.05 s sooner, z unchanged within 0.02 s."""
    g = ROBUST.replace(accel_max_z_brake_climb_m_s2=5.5, brake_climb_margin_fraction=0.555,
                       brake_climb_collective_fraction=0.2, attitude_lead_s=0.04, xy_feedback_delay_s=0.08)

    def settle(r, ax, d=10.0):
        out = np.nonzero(np.abs(r.col(ax) - d) > 0.02 * d)[0]
        return r.col("t")[out[-1] + 1]
    plain = simulate(AF, g, (10.0, 10.0, 10.0), 6.0)
    dead = simulate(AF, g.replace(z_lag_priority_deadband_m_s=0.3), (10.0, 10.0, 10.0), 6.0)
    assert settle(dead, "x") < settle(plain, "x") - 0.05
    assert abs(settle(dead, "z") - settle(plain, "z")) < 0.02
    assert dead.col("x").max() <= 10.0 * 1.01
