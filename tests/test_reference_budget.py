"""The reference budget of session 6 (quadlink/control/budget.py, docs/control.md 11.3,
docs/history/batch-sessions.md "Session 6").

* The vertical reference never passes its target, also when its up-limit drops while it brakes a descent (the
  observer laws re-cap it with the thrust estimate every tick): at 0791556 the default gains' z reference reached
  -8.22 m on a -8 m step.
* The x/y reference's budget keeps the explicit reserve (reserve_tilt_deg, reserve_thrust_m_s2) at every tick, in
  every phase of the vertical plan, for climbs, descents and a horizontal-only step.
* xy_feedback_delay_s: the x/y feedback compares the vehicle with the lagged reference; it removes the catch-up
  overshoot of a horizontal step (17.8 % on (0, 8, 0) without it). tilt_z_lead_s: the tilt on the falling vertical
  thrust of then -- a short move on a long climb (1.3, -1.3, 8.0) 7.8 % -> 1.2 %, and it leaves a vehicle that lags
  its climb alone (its z settling unchanged).
* The default gains (robust.toml) on steps the tuning never saw: overshoot <= 2 % (35 % at 0791556).
* batch == scalar with per-vehicle reserves, delays and descent braking; the fields are validated; all default 0.
"""

import math

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control import budget as budgets
from quadlink.control.reference import DelayLine, StepShaper
from quadlink.core.ops import ARRAY, SCALAR
from quadlink.core.params import Gains, ParamError, load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch
from quadlink.sim.closedloop import simulate

AF = load_airframe()
ROBUST = load_gains("robust")
HEAVY = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.3})
NEW_FIELDS = ("reserve_tilt_deg", "reserve_thrust_m_s2", "xy_feedback_delay_s", "accel_max_z_brake_descent_m_s2",
              "tilt_z_lead_s")


def test_new_fields_are_off_by_default_and_validated():
    for name in NEW_FIELDS:
        assert Gains.__dataclass_fields__[name].default == 0.0
        assert getattr(load_gains("paper"), name) == 0.0
    with pytest.raises(ParamError, match="reserve_tilt_deg must be < tilt_max_deg"):
        ROBUST.replace(reserve_tilt_deg=ROBUST.tilt_max_deg)
    for name, bad in (("reserve_thrust_m_s2", -0.5), ("xy_feedback_delay_s", 1.5), ("reserve_tilt_deg", -1.0),
                      ("tilt_z_lead_s", -0.1),
                      ("accel_max_z_brake_descent_m_s2", float("nan"))):
        with pytest.raises(ParamError, match=name):
            ROBUST.replace(**{name: bad})


def _descent(hold: bool, depth_m: float, a_drop: float, brake_descent=None):
    """A StepShaper from rest to -depth_m whose up-limit a_max drops from 9 to a_drop m/s^2 as soon as it starts
    braking (the observer's thrust estimate dips mid-brake); returns the lowest r and the largest up-acceleration."""
    sh = StepShaper(14.0, 9.0, 1 / 250, a_max_neg=5.3, smooth_s=0.0, a_brake_descent=brake_descent)
    if hold:
        sh.hold_brake_up()
    sh.reset(0.0)
    lo, a_up = 0.0, 0.0
    for _ in range(int(12 * 250)):
        r, v, a = sh.step(-depth_m)
        if a > 0.0 and v < 0.0:
            sh.a_max = a_drop
        lo, a_up = min(lo, r), max(a_up, a)
    assert sh.r == pytest.approx(-depth_m, abs=1e-6)
    return lo, a_up


@pytest.mark.parametrize("depth", [0.5, 3.0, 8.0, 20.0, 60.0])
def test_z_reference_never_passes_its_target_when_its_limit_drops_mid_brake(depth):
    lo, a_up = _descent(True, depth, 6.0)
    assert lo >= -depth - 1e-9                       # the shaper's peak is the target itself
    assert a_up <= 9.0 + 1e-12                       # and it brakes with no more than it planned on
    if depth >= 3.0:                                 # the old clip (a_max of this tick) passes the target
        assert _descent(False, depth, 6.0)[0] < -depth - 0.01


@pytest.mark.parametrize("depth", [3.0, 8.0, 20.0])
def test_descent_braking_limit_is_used_and_kept(depth):
    lo, a_up = _descent(True, depth, 6.0, brake_descent=4.0)
    assert lo >= -depth - 1e-9 and a_up == pytest.approx(4.0, abs=1e-9)


def test_step_shaper_float_path_is_bit_identical_with_hold_and_descent_limit():
    class Generic(SCALAR):
        pass

    rng = np.random.default_rng(6)
    fast = StepShaper(9.0, 8.0, 1 / 250, a_max_neg=5.0, a_brake_descent=6.0)
    slow = StepShaper(9.0, 8.0, 1 / 250, ops=Generic, a_max_neg=5.0, a_brake_descent=6.0)
    for sh in (fast, slow):
        sh.hold_brake_up()
        sh.reset(0.3)
    tgt = 0.0
    for i in range(2000):
        if i % 250 == 0:
            tgt = float(rng.uniform(-20, 20))
        if i % 90 == 0:
            fast.a_max = slow.a_max = float(rng.uniform(4, 8))
        assert fast.step(tgt) == slow.step(tgt)


def test_default_z_reference_does_not_pass_a_long_descent():
    res = simulate(AF, ROBUST, (4.0, 0.0, -8.0), 6.0)
    assert res.col("zr").min() >= -8.0 - 1e-6
    assert res.col("z").min() >= -8.0 * 1.02


STEPS = ((4.0, 0.0, -8.0), (3.0, 3.0, -6.0), (-3.0, -3.0, -3.0), (0.0, 8.0, 0.0), (10.0, 10.0, 10.0), (-3.1, -0.6, 8.1))


@pytest.mark.parametrize("target", STEPS)
def test_xy_budget_keeps_the_reserve_at_every_tick(target, monkeypatch):
    g = ROBUST if ROBUST.reserve_tilt_deg > 0 else ROBUST.replace(reserve_tilt_deg=4.0)
    g = g.replace(reserve_thrust_m_s2=0.5)
    seen = []
    real = budgets.observer_budget

    def spy(ctl, tz, fz_r, f_max, *a):
        out = real(ctl, tz, fz_r, f_max, *a)
        seen.append((fz_r, f_max, *out))
        return out
    monkeypatch.setattr(budgets, "observer_budget", spy)
    simulate(AF, g, target, 4.0)
    fz, f, budget, a_brake = np.array(seen).T
    assert len(fz) >= 4 * 250
    tan_r = math.tan(math.radians(g.tilt_max_deg - g.reserve_tilt_deg))
    # the vehicle may tilt to tilt_max on the thrust circle of radius f; the reference keeps reserve_tilt_deg of the
    # tilt and reserve_thrust_m_s2 of the radius, whenever its budget is above the 0.1 m/s^2 floor
    circle = np.sqrt(np.maximum((f - g.reserve_thrust_m_s2) ** 2 - fz * fz, 0))
    on = budget > 0.1 + 1e-9
    assert on.mean() > 0.5
    assert np.all(budget[on] <= np.maximum(fz[on], 0) * tan_r + 1e-9)
    assert np.all(budget[on] <= circle[on] + 1e-9)
    # the braking plan counts on no more than the reference envelope gives at any vertical specific force
    grid = np.linspace(0.0, 25.0, 2501)[:, None]
    peak = np.max(np.minimum(grid * tan_r, np.sqrt(np.maximum((f - g.reserve_thrust_m_s2) ** 2 - grid ** 2, 0))), axis=0)
    assert np.all(a_brake <= np.maximum(peak, 0.1) + 1e-9)


def test_feedback_on_the_lagged_reference_removes_the_catch_up_overshoot():
    """A horizontal step: the tilt lags the position loop's command by the attitude command filter (~2/wn); the
    feedback against this tick's reference fights that lag, runs out of tilt while braking and overshoots."""
    g = ROBUST.replace(attitude_filter_wn_rad_s=13.0, jerk_filter_s=0.06, xy_brake_after_z_fraction=0.0)
    wn = g.attitude_filter_wn_rad_s
    over = {}
    for d in (0.0, 2.0 / wn):
        res = simulate(AF, g.replace(xy_feedback_delay_s=d), (0.0, 8.0, 0.0), 6.0)
        over[d] = 100.0 * (res.col("y").max() - 8.0) / 8.0
    assert over[0.0] > 5.0 and over[2.0 / wn] < 1.0, over


def test_tilt_lead_on_a_short_move_with_a_long_climb():
    """The climb starts to brake: the vertical specific force falls from ~18 to ~5 m/s^2 within the jerk filter while
    the tilt the same horizontal braking needs rises from ~9 to ~31 deg behind the command filter."""
    over = {}
    for lead in (0.0, ROBUST.tilt_z_lead_s or 0.126):
        res = simulate(AF, ROBUST.replace(tilt_z_lead_s=lead), (1.3, -1.3, 8.0), 6.0)
        over[lead] = 100.0 * (res.col("x").max() - 1.3) / 1.3
    assert over[0.0] > 4.0 and max(over.values()) == over[0.0] and min(over.values()) < 2.0, over


@pytest.mark.slow            # > ~2 s of CPU: make test, not make check
def test_tilt_lead_leaves_a_vehicle_that_lags_its_climb_alone():
    """Heavy vehicles short of thrust lag their climb (s8 < 0): a larger tilt then would take thrust from z."""
    m, w = np.array([1.3, 1.2]), np.array([0.93, 0.9])
    plant = Stacked.broadcast(AF, 2, mass_kg=AF.mass_kg * m, omega_max_rad_s=AF.omega_max_rad_s * w,
                              motor_tau_s=np.full(2, 0.015))
    z = {lead: simulate_batch(plant, ROBUST.replace(tilt_z_lead_s=lead), duration_s=6.0, model=AF).settling_s["z"]
         for lead in (0.0, 0.126)}
    assert np.all(np.abs(z[0.126] - z[0.0]) < 0.03), z


def _unseen(n, seed):
    return [tuple(float(round(c, 1)) for c in t) for t in np.random.default_rng(seed).uniform(-10, 10, (n, 3))]


@pytest.mark.slow            # > ~2 s of CPU (2.5-2.8 s alone): make test, not make check
def test_default_gains_on_steps_the_tuning_never_saw():
    steps = [(-3.0, -3.0, -3.0), (3.0, 3.0, -6.0), (0.0, 8.0, 0.0), (5.0, 5.0, 0.0)] + _unseen(8, 2026)
    tg = np.array(steps)
    gs = [ROBUST] * len(steps)
    r = simulate_batch(Stacked.broadcast(AF, len(gs)), Stacked.of(gs), (tg[:, 0], tg[:, 1], tg[:, 2]), 10.0,
                       model=AF, hold_s=1.0)
    for k, t in enumerate(steps):
        for ax, c in zip("xyz", t):
            if c != 0.0:
                ov = float(r.overshoot_pct[ax][k])
                assert ov <= 2.0, f"{t} {ax}: overshoot {ov:.2f} %"
                assert np.isfinite(float(r.settling_s[ax][k])), f"{t} {ax} did not settle"


def test_delay_line_per_vehicle_reads_its_own_delay():
    one, many = DelayLine(3.0), DelayLine(np.array([0.0, 3.0, 5.0]))
    one.reset(0.0, 0.0), many.reset(np.zeros(3), np.zeros(3))
    for i in range(1, 12):
        r1, _ = one.step(float(i), -float(i))
        rm, vm = many.step(np.full(3, float(i)), np.full(3, -float(i)))
        assert r1 == max(i - 3, 0)
        assert list(rm) == [i, max(i - 3, 0), max(i - 5, 0)] and list(vm) == [-i, -max(i - 3, 0), -max(i - 5, 0)]


@pytest.mark.slow            # > ~2 s of CPU (2.5-2.8 s alone): make test, not make check
def test_batch_equals_scalar_with_per_vehicle_reserves_and_delays():
    gs = [ROBUST.replace(reserve_tilt_deg=0.0, reserve_thrust_m_s2=0.0, xy_feedback_delay_s=0.0,
                         accel_max_z_brake_descent_m_s2=0.0, tilt_z_lead_s=0.1),
          ROBUST.replace(reserve_tilt_deg=6.0, reserve_thrust_m_s2=1.0, xy_feedback_delay_s=0.1,
                         accel_max_z_brake_descent_m_s2=4.0),
          ROBUST.replace(reserve_tilt_deg=2.0, xy_feedback_delay_s=0.2, tilt_z_lead_s=0.0, jerk_filter_s=0.2)]
    assert_batch_equals_scalar([AF, HEAVY, AF], gs, (4.0, -2.0, -6.0), 4.0, what="descent: ")
    assert_batch_equals_scalar([HEAVY, AF, AF], gs, (-3.0, 5.0, 6.0), 4.0, what="climb: ")


def test_envelope_array_and_float_paths_agree():
    from quadlink.control.controller import SMCController
    g = ROBUST.replace(reserve_tilt_deg=5.0, reserve_thrust_m_s2=1.2)
    ctl = SMCController(AF, g, 250.0)
    fz = np.linspace(-2.0, 21.0, 47)
    ref = [budgets.envelope_float(ctl, float(v)) for v in fz]
    ctl.ops = ARRAY
    assert np.allclose(budgets.envelope(ctl, fz), ref, rtol=0, atol=1e-12)
