"""The coupled z-x/y reference (Gains.coupled_xy_accel_m_s2, docs/control.md 11.3): off by default.

* Off (0, the default and every older gains file): the references are the ones built before the field existed.
* The climb on the thrust circle: the vertical reference's up-acceleration a_on with the coupled share a_c and the
  one without it, a_off, obey (g + a_on)^2 + a_c^2 = (g + a_off)^2 (the same specific thrust, part of it tilted).
* The z lag priority never cuts the x/y budget below a_c while the vertical reference accelerates up (and never
  gives x/y more than the envelope at the vertical reference's specific force).
* batch == scalar with per-vehicle shares (one vehicle off, one on) in one batch.
The plan's population figures (it is not a default) are in docs/history/batch-sessions.md, "The coupled plan".
"""

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control.controller import SMCController
from quadlink.core.params import Gains, load_airframe, load_gains

AF = load_airframe()
ROBUST = load_gains("robust")
G = AF.gravity_m_s2
HEAVY = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.3})     # T/W ~1.55: the climb is margin-limited


def test_off_by_default():
    assert Gains.__dataclass_fields__["coupled_xy_accel_m_s2"].default == 0.0
    assert load_gains("paper").coupled_xy_accel_m_s2 == 0.0


def _run(gains, ticks, af=HEAVY, s8=None):
    """A controller on a vehicle at rest at the origin heading for [10, 10, 10]; the x/y shaper's (a_lim, a_brake)
    of the last tick, with the last tick's s8 forced if given."""
    ctl = SMCController(af, gains, 250.0)
    state = [0.0] * 12
    ctl.start(state, (10.0, 10.0, 10.0), 0.0)
    seen = {}
    step = ctl.shape_xy.step

    def spy(tx, ty, a_lim=None, a_brake=None):
        seen["a_lim"], seen["a_brake"] = a_lim, a_brake
        return step(tx, ty, a_lim, a_brake)
    ctl.shape_xy.step = spy
    for _ in range(ticks):
        if s8 is not None:
            ctl.s = ctl.s[:3] + (s8,) + ctl.s[4:]
        ctl.update_position(state)
    return ctl, seen["a_lim"], seen["a_brake"]


@pytest.mark.parametrize("a_c", [1.0, 3.0, 4.5])
def test_climb_is_capped_on_the_thrust_circle(a_c):
    off, _, _ = _run(ROBUST, 1)                                 # one tick: the same thrust-scale estimate
    on, _, _ = _run(ROBUST.replace(coupled_xy_accel_m_s2=a_c), 1)
    a_off, a_on = off.shape_z.a_max, on.shape_z.a_max
    assert a_off < ROBUST.accel_max_z_m_s2 - 0.5                 # the margin, not the gains' cap, limits the climb
    assert (G + a_on) ** 2 + a_c ** 2 == pytest.approx((G + a_off) ** 2, rel=1e-12)
    assert a_on < a_off


@pytest.mark.parametrize("s8", [-2.0, -0.3, 0.0])
def test_lag_priority_keeps_the_coupled_share_while_z_climbs(s8):
    """Behind its climb (s8 < 0) the plain priority leaves x/y only its braking plan; with the coupled share x/y
    keeps at least min(a_c, budget at the vertical reference's specific force), never more than that budget."""
    a_c = 4.5                       # above the plain braking plan (3.16 m/s^2 here): the floor is the share
    g_on = ROBUST.replace(coupled_xy_accel_m_s2=a_c)
    ctl, lim, brake = _run(g_on, 5, s8=s8)
    assert ctl.shape_z.a > 0.0                                    # still accelerating up
    _, lim_free, _ = _run(g_on.replace(z_lag_priority_1_s=0.0), 5, s8=s8)   # no priority: the plain budget
    assert lim <= lim_free + 1e-12
    assert lim >= min(a_c, lim_free) - 1e-12
    if s8 == -2.0:
        _, lim_off, brake_off = _run(ROBUST, 5, s8=s8)
        assert lim_off == pytest.approx(min(brake_off, lim_off))   # the plain priority: the braking plan only
        assert lim > lim_off + 0.5


@pytest.mark.parametrize("target, lam_off", [((6.0, -4.0, 5.0), 0.25), ((4.0, 0.0, -8.0), 0.25),
                                             ((4.0, 0.0, -8.0), 0.0)])
def test_batch_equals_scalar_with_per_vehicle_shares(target, lam_off):
    """Two vehicles, one off and one on (and a different airframe), in one batch reproduce each scalar
    quadlink.sim.closedloop.simulate log (the tolerance of tests/test_laws.py). The descent and the vehicle
    without the after-z plan (lambda 0) catch a plan switched on for the whole batch because one vehicle asks for it
    (before: the off vehicle flew the coupled plan beside an on one, x overshoot 0.03 -> 8.1 % on (4, 0, -8))."""
    afs = [AF, HEAVY.__class__(**{**HEAVY.__dict__, "motor_tau_s": 0.01})]
    gs = [ROBUST.replace(thrust_ceiling_fraction=0.85, xy_brake_after_z_fraction=lam_off),
          ROBUST.replace(coupled_xy_accel_m_s2=3.5, accel_max_z_down_m_s2=6.4, thrust_ceiling_fraction=0.85)]
    res = assert_batch_equals_scalar(afs, gs, target, 3.0)
    assert np.abs(res.log[:, 1:13, 1] - res.log[:, 1:13, 0]).max() > 1e-3
