"""The x/y braking plan on the vertical plan's own braking curve, and the x/y shaper's final gain
(Gains.xy_joint_schedule, Gains.shaper_gain_xy_1_s; quadlink/control/jointplan.py, docs/control.md 11.13): both 0 (off)
by default.

* ramp_delay: the equivalent step of the budget's rise is the deficit's integral over the step height (numeric
  quadrature of the closed form, with and without the a_max cap).
* rise_time against the vertical shaper itself: at every tick of a climb's braking, the predicted t1 equals the
  equivalent step measured on StepShaper's own later accelerations (the budget linear in a_z), to 2 ticks, where
  budget.brake_after_z's t_z misses it by more.
* The safe side: the x/y speed under the true budget is never above the speed under the step, the stop never beyond.
* Closed loop: the nominal [10, 10, 10] step settles x/y sooner with the field, the raw x/y plan does not pass its
  target; the shaper gain: k as asked (bounds), the default unchanged; batch == scalar with per-vehicle values.
"""
import math

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control import jointplan
from quadlink.control import reference as ref
from quadlink.control.budget import stop_time
from quadlink.control.controller import SMCController
from quadlink.core.ops import ARRAY, SCALAR
from quadlink.core.params import Gains, load_airframe, load_gains

AF = load_airframe()
ROBUST = load_gains("robust").replace(xy_joint_schedule=0.0, shaper_gain_xy_1_s=0.0)   # S10_ZP: both off
DT = 1.0 / 250.0


def test_off_by_default():
    for name in ("xy_joint_schedule", "shaper_gain_xy_1_s"):
        assert Gains.__dataclass_fields__[name].default == 0.0
        assert getattr(load_gains("paper"), name) == 0.0 and getattr(load_gains("tuned"), name) == 0.0
    assert (load_gains("robust").xy_joint_schedule, load_gains("robust").shaper_gain_xy_1_s) == (1.0, 12.0)  # S11_J


@pytest.mark.parametrize("a_r, a, k, a1, a2u, a2s", [
    (4.7, 4.7, 12.0, 3.03, 5.83, 5.62),      # the nominal: capped below the hover value
    (4.7, 4.7, 12.0, 3.03, 5.83, 5.83),      # no cap: A / k over the step
    (2.0, 4.7, 12.0, 3.03, 5.83, 5.62),      # already in the linear region (a_r < a)
    (6.0, 6.0, 8.0, 2.0, 6.0, 3.0),          # a low cap: most of the rise is above it
    (0.3, 4.7, 12.0, 3.03, 5.83, 5.62),      # the rise is under the cap from the start: no delay
])
def test_ramp_delay_is_the_deficit_over_the_step(a_r, a, k, a1, a2u, a2s):
    t = np.linspace(0.0, 3.0, 300001)
    b = np.minimum(a2u - (a2u - a1) * (a_r / a) * np.exp(-k * t), a2s)
    want = np.trapezoid(a2s - b, t) / (a2s - a1)
    assert jointplan.ramp_delay(a_r, a, k, a1, a2u, a2s) == pytest.approx(want, abs=1e-6)
    arr = jointplan.ramp_delay(np.full(2, a_r), a, k, a1, a2u, np.full(2, a2s), ARRAY)
    assert arr == pytest.approx([want, want], abs=1e-6)


def _climb(a_up=9.0, a_dn=4.7, k=12.0, target=10.0):
    """A StepShaper climbing 0 -> target (no jerk filter): its raw (r, v, a) per tick."""
    s = ref.StepShaper(14.0, a_up, DT, smooth_s=0.0, a_max_neg=a_dn, gain_1_s=k)
    s.reset(0.0)
    out = []
    for _ in range(int(4.0 / DT)):
        s.step(target)
        out.append((s.r, s.v, s.a))
    return s, np.array(out)


@pytest.mark.parametrize("a_dn, k", [(4.7, 12.0), (4.7, 6.0), (6.0, 12.0)])
def test_rise_time_is_the_shapers_own(a_dn, k):
    """The x/y budget is linear in z's acceleration (the envelope's tilt side): b = a2u - (a2u - a1) (-a_z / a). At
    each braking tick the equivalent step measured on the shaper's later ticks is the predicted t1 (2 ticks)."""
    a1, a2u, a2s = 3.03, 5.83, 5.62
    s, x = _climb(a_dn=a_dn, k=k)
    b = np.minimum(a2u - (a2u - a1) * np.maximum(-x[:, 2], 0.0) / a_dn, a2s)
    brk = np.nonzero((x[:, 1] > 0.0) & (x[:, 2] < -1e-9))[0]
    worst_new = worst_old = 0.0
    for i in brk[::10]:
        if x[i, 1] < 0.05:
            break
        r, v, _ = x[i - 1]                           # the state this tick's step starts from
        measured = np.sum(a2s - b[i:]) * DT / (a2s - a1)
        got = jointplan.rise_time(10.0 - r, v, a_dn, s.k, s.tau, a1, a2u, a2s)
        old = stop_time(10.0 - r, v, a_dn)
        worst_new, worst_old = max(worst_new, abs(got - measured)), max(worst_old, abs(old - measured))
    assert worst_new <= 2 * DT, worst_new
    assert worst_old > 3 * DT                        # budget.brake_after_z's t_z (as before) does not


def test_rise_time_cruise_and_away():
    """Below its curve the plan cruises first (at max(v, 0.5)); moving away keeps stop_time's time."""
    a, k, tau = 4.7, 12.0, 0.02
    e, v = 8.0, 3.0
    d_b = v * v / (2 * a) + a / (2 * k * k)
    want = (e - v * tau - d_b) / v + (v - a / k) / a + jointplan.ramp_delay(a, a, k, 3.0, 5.8, 5.6)
    assert jointplan.rise_time(e, v, a, k, tau, 3.0, 5.8, 5.6) == pytest.approx(want, rel=1e-12)
    assert jointplan.rise_time(2.0, -1.0, a, k, tau, 3.0, 5.8, 5.6) == stop_time(2.0, -1.0, a)


def test_the_step_is_on_the_safe_side():
    """Braking from v under the true rising budget vs the step at t1 = delta: the true speed is never above the step's."""
    a_r, a, k, a1, a2u, a2s = 4.7, 4.7, 12.0, 3.03, 5.83, 5.62
    delta = jointplan.ramp_delay(a_r, a, k, a1, a2u, a2s)
    t = np.arange(0.0, 2.0, 1e-4)
    true_b = np.minimum(a2u - (a2u - a1) * (a_r / a) * np.exp(-k * t), a2s)
    step_b = np.where(t < delta, a1, a2s)
    v0 = 6.0
    v_true, v_step = v0 - np.cumsum(true_b) * 1e-4, v0 - np.cumsum(step_b) * 1e-4
    assert np.all(v_true <= v_step + 1e-9)
    assert abs(v_true[-1] - v_step[-1]) < 1e-3       # the same deficit in total
    stop = lambda vv: np.sum(np.maximum(vv, 0.0)) * 1e-4         # noqa: E731
    assert stop(v_true) <= stop(v_step)


def _raw_x(g, target=(10.0, 10.0, 10.0), duration=5.0):
    rec, ps = [], ref.PlanarShaper.step

    def planar(self, tx, ty, a_lim=None, a_brake=None):
        out = ps(self, tx, ty, a_lim, a_brake)
        rec.append((self.rx, self.ry))
        return out
    from quadlink.sim.closedloop import simulate
    ref.PlanarShaper.step = planar
    try:
        res = simulate(AF, g, target, duration)
    finally:
        ref.PlanarShaper.step = ps
    return res, np.array(rec)


def _band_entry(t, sig, d):
    out = np.nonzero(np.abs(sig - d) > 0.02 * abs(d))[0]
    return float(t[out[-1] + 1])


@pytest.mark.slow
def test_nominal_step_settles_sooner_and_the_plan_does_not_overshoot():
    base, raw0 = _raw_x(ROBUST)
    joint, raw1 = _raw_x(ROBUST.replace(xy_joint_schedule=1.0))
    both, raw2 = _raw_x(ROBUST.replace(xy_joint_schedule=1.0, shaper_gain_xy_1_s=12.0))
    t = base.col("t")
    ts = [_band_entry(t, r.col("x"), 10.0) for r in (base, joint, both)]
    assert ts[1] < ts[0] - 0.005 and ts[2] < ts[1] - 0.01, ts
    for raw in (raw0, raw1, raw2):
        assert raw[:, 0].max() <= 10.0 + 1e-6 and raw[:, 1].max() <= 10.0 + 1e-6    # the plan stops at the target
    assert base.col("z")[-1] == pytest.approx(joint.col("z")[-1], abs=1e-6)


def test_xy_shaper_gain_and_its_descent_gate():
    """k as asked (the shaper's bounds), applied before each tick except while the vertical plan descends."""
    def ctl_of(value, target):
        c = SMCController(AF, ROBUST.replace(shaper_gain_xy_1_s=value))
        c.target = target
        jointplan.gate_gain(c)
        return c
    assert ctl_of(0.0, (5.0, 0.0, 5.0)).shape_xy.k == ref.SHAPER_GAIN_1_S and ctl_of(0.0, (0, 0, 0)).xy_gain is None
    assert ctl_of(12.0, (5.0, 0.0, 5.0)).shape_xy.k == 12.0                   # a climb
    assert ctl_of(12.0, (5.0, 0.0, 0.0)).shape_xy.k == 12.0                   # a level move
    assert ctl_of(12.0, (5.0, 0.0, -5.0)).shape_xy.k == ref.SHAPER_GAIN_1_S   # a descent: the shaper's own
    c = ctl_of(12.0, (5.0, 0.0, 0.0))
    c.shape_z.v = -0.5                                                        # still moving down
    jointplan.gate_gain(c)
    assert c.shape_xy.k == ref.SHAPER_GAIN_1_S
    assert ctl_of(100.0, (1.0, 0.0, 0.0)).shape_xy.k == pytest.approx(0.25 / max(2 * DT, 0.02))   # capped
    c = ctl_of(12.0, (5.0, 0.0, 5.0))
    c.joint_t1, c.shape_xy.vx = 1.0, 0.9 * c.shape_xy.a_max          # x/y's quickest stop 0.9 s < z's rise 1 s
    jointplan.gate_gain(c)
    assert c.shape_xy.k == ref.SHAPER_GAIN_1_S
    c.shape_xy.vx = 1.1 * c.shape_xy.a_max                            # ... 1.1 s: its approach comes at hover
    jointplan.gate_gain(c)
    assert c.shape_xy.k == 12.0


@pytest.mark.slow
def test_a_short_xy_move_ending_while_z_brakes_keeps_its_overshoot():
    """(-2.2, 1.9, 6.2) (bench/nominal_steps.py --random 100 --seed 71370): its x/y move ends while z brakes its climb
    (low collective); the gain there overshot x 2.55 % (joint alone 1.49 %). With the gate: as joint alone."""
    from quadlink.sim.closedloop import simulate
    target = (-2.2, 1.9, 6.2)

    def os_x(g):
        return float(np.max(-(simulate(AF, g, target, 4.0).col("x") - target[0]) / abs(target[0]))) * 100.0
    joint = ROBUST.replace(xy_joint_schedule=1.0)
    assert os_x(joint.replace(shaper_gain_xy_1_s=12.0)) <= os_x(joint) + 0.05


def test_batch_equals_scalar_with_per_vehicle_values():
    """Off, joint, joint + gain (and a heavier airframe) in one batch reproduce each scalar log."""
    heavy = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.25, "motor_tau_s": 0.01})
    afs = [AF, heavy, AF]
    gs = [ROBUST, ROBUST.replace(xy_joint_schedule=1.0),
          ROBUST.replace(xy_joint_schedule=1.0, shaper_gain_xy_1_s=12.0)]
    res = assert_batch_equals_scalar(afs, gs, (6.0, -4.0, 5.0), 3.0)
    assert math.isfinite(float(res.log[-1, 7, 1]))


def test_bad_values_are_refused():
    with pytest.raises((ValueError, TypeError)):
        ROBUST.replace(xy_joint_schedule=0.5)
    with pytest.raises((ValueError, TypeError)):
        ROBUST.replace(shaper_gain_xy_1_s=-1.0)


def test_vehicle_rise_time_is_on_the_plans_clock():
    """A vehicle flying the jerk-filtered plan is the raw plan T/2 late: its rise time on the plan's clock is the plan's
    (to 2 ticks); one further behind (a weak vehicle) keeps the extra (to 3)."""
    from types import SimpleNamespace
    a1, a2u, a2s, a = 3.03, 5.83, 5.62, 4.7
    s, x = _climb(a_dn=a)
    lag = 16                                              # T/2 = 0.064 s at 250 Hz
    ctl = SimpleNamespace(shape_z=s, ops=SCALAR, gains=ROBUST.replace(jerk_filter_s=2 * lag * DT))
    brk = np.nonzero((x[:, 1] > 0.5) & (x[:, 2] < -1e-9))[0]
    for i in brk[3 * lag + 25::15]:                      # past the velocity loop's transient at the switch (0.1 s)
        plan = jointplan.rise_time(10.0 - x[i, 0], x[i, 1], a, s.k, s.tau, a1, a2u, a2s)
        veh = jointplan.vehicle_rise_time(ctl, 10.0 - x[i - lag, 0], x[i - lag, 1], a, a1, a2u, a2s)
        assert veh == pytest.approx(plan, abs=2 * DT), i
        later = jointplan.vehicle_rise_time(ctl, 10.0 - x[i - 3 * lag, 0], x[i - 3 * lag, 1], a, a1, a2u, a2s)
        assert later == pytest.approx(plan + 2 * lag * DT, abs=3 * DT), i
