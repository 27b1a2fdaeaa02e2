"""The x/y feedback's delay follows the attitude lead's fade (quadlink/control/feedforward.py, docs/control.md 11.3
"Session 7"): delay = xy_feedback_delay_s + attitude_lead_s x (1 - fade) while the vertical reference does not climb.

* FadingDelay reads n0 + e ticks ago, the fraction by linear interpolation (closed form on a ramp); e = 0 is exactly
  reference.DelayLine's value; per-vehicle arrays equal the scalar one by one.
* the controller's extra delay: 0 at full lead (fade 1), attitude_lead_s at fade 0 (a descent), 0 while climbing;
  with attitude_lead_s 0 the x/y delay line is reference.DelayLine (S6 flies as before).
* physics: S7_D's small lateral move on a descent overshot 10.5 % with a fixed 0.08 s delay; with the fading delay it
  stays under 4 %.
"""

import numpy as np
import pytest

from quadlink.control import feedforward
from quadlink.control.controller import SMCController
from quadlink.control.reference import DelayLine
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.closedloop import simulate

AF = load_airframe()
ROBUST = load_gains("robust")
S7_D = ROBUST.replace(accel_max_z_brake_climb_m_s2=5.5, brake_climb_margin_fraction=0.555,
                      brake_climb_collective_fraction=0.2, attitude_lead_s=0.04, xy_feedback_delay_s=0.08,
                      z_lag_priority_deadband_m_s=0.3)


@pytest.mark.parametrize("e", [0.0, 0.25, 0.4, 1.0, 3.7])
def test_fading_delay_reads_a_ramp_at_its_fractional_delay(e):
    d = feedforward.FadingDelay(3.0, 4.0)
    d.reset(0.0, 0.0)
    for i in range(1, 30):
        r, v = d.step(float(i), -2.0 * i, e)
    assert r == pytest.approx(29 - 3 - e, abs=1e-12) and v == pytest.approx(-2.0 * (29 - 3 - e), abs=1e-12)
    d.reset(0.0, 0.0)
    for i in range(1, 30):                                   # e beyond e_max is clipped
        r, _ = d.step(float(i), 0.0, 9.0)
    assert r == pytest.approx(29 - 7, abs=1e-12)


def test_fading_delay_without_extra_is_the_delay_line_and_per_vehicle_equals_scalar():
    rng = np.random.default_rng(3)
    xs = rng.normal(size=(40, 3))
    es = rng.uniform(0.0, 4.0, size=(40, 3))
    n0, emax = np.array([0.0, 3.0, 8.0]), np.array([0.0, 4.0, 2.5])
    many = feedforward.FadingDelay(n0, emax, ops=np)
    ones = [feedforward.FadingDelay(float(n0[k]), float(emax[k])) for k in range(3)]
    plain, fad0 = DelayLine(8.0), feedforward.FadingDelay(8.0, 4.0)
    many.reset(np.zeros(3), np.zeros(3))
    for t in range(40):
        rm, vm = many.step(xs[t], -xs[t], es[t])
        for k in range(3):
            r1, v1 = ones[k].step(float(xs[t, k]), -float(xs[t, k]), float(es[t, k]))
            assert (rm[k], vm[k]) == (r1, v1)
        assert plain.step(xs[t, 0], 0.0) == fad0.step(xs[t, 0], 0.0, 0.0)   # bit-identical


def _extra_s(g, azr, vz):
    ctl = SMCController(AF, g, rate_hz=100.0)
    ctl.shape_z.v = vz
    return feedforward.delay_extra_ticks(ctl, azr) * ctl.dt


def test_extra_delay_is_the_faded_part_of_the_lead():
    gz = AF.gravity_m_s2
    assert _extra_s(S7_D, 0.0, 0.0) == 0.0                             # hover / level: full lead, the configured delay
    assert _extra_s(S7_D, -0.5 * gz, -1.0) == pytest.approx(0.04)       # a descent: fade 0, + the whole lead
    assert _extra_s(S7_D, -0.1 * gz, -1.0) == pytest.approx(0.02)       # half-way through the fade
    assert _extra_s(S7_D, -0.5 * gz, 1.0) == 0.0                        # a climb's braking keeps the configured delay
    assert isinstance(SMCController(AF, ROBUST, rate_hz=100.0).delay_xy[0], DelayLine)   # lead 0: as before
    assert isinstance(SMCController(AF, S7_D, rate_hz=100.0).delay_xy[0], feedforward.FadingDelay)


def test_small_lateral_move_on_a_descent_does_not_overshoot():
    """(0.2, -0.6, -4.6): y overshot 10.5 % with the fixed 0.08 s delay (S7_D at b314144); the delay that follows the
    fade keeps it under 4 %."""
    r = simulate(AF, S7_D, (0.2, -0.6, -4.6), 6.0)
    y = r.col("y")
    assert np.isfinite(y).all() and abs(y[-1] + 0.6) < 0.01
    assert (-y.min() - 0.6) / 0.6 < 0.04
