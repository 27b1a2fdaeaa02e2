"""The x/y braking plan held while the vertical reference moves (Gains.xy_brake_plan_hold; quadlink/control/budget.py
hold_brake_plan, docs/control.md 11.3): off (0) by default.

The raw x/y reference (reference.PlanarShaper) stops at its target only if the deceleration its braking curve counted
on (a_brake) is never above a budget it is given later (its docstring). With the after-z plan and the vehicle's own
vertical stop time (xy_brake_vehicle_z_factor), a vehicle that overshoots its climb (it brakes z slower than the
reference: issue 10's light vehicles with slow motors, 123#623) lengthens t_z mid-brake, the plan falls, and the z lag
priority's floor min(a_brake, budget) falls with it: the shaper is above its new curve and the *reference* overshoots.

Physics (a scripted vehicle: x/y on the raw reference, z on the vertical reference until its climb brakes below
2 m/s, then braking at 2 m/s^2 where the reference brakes at 4.7 -- it passes the target -- and a perfect estimator
kappa_hat = 1, d_hat = 0): off, the plan falls by 0.6 m/s^2 in a tick and the raw reference passes the x target by
4.1 % (asserted > 3 %); held, 0.7 % (asserted < 1 %: what is left is the two-stage plan's equivalent deceleration)
and the plan is non-decreasing. A vehicle on its vertical reference gets the same plan either way. Removing the hold
fails the second test.
"""

from pathlib import Path

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control.controller import SMCController
from quadlink.core.params import Gains, load_airframe, load_gains

AF = load_airframe()
S8_R0_PATH = Path(__file__).resolve().parents[1] / "bench" / "gains_front" / "S8_R0.toml"
S8_R0 = load_gains(S8_R0_PATH)
DT = 1.0 / 250.0
LATE_M_S = 2.0     # the vehicle leaves its vertical reference below this climb speed (its braking fades)


def test_off_by_default():
    assert Gains.__dataclass_fields__["xy_brake_plan_hold"].default == 0.0
    assert load_gains("paper").xy_brake_plan_hold == 0.0
    assert load_gains(S8_R0_PATH.parent / "S6.toml").xy_brake_plan_hold == 0.0     # robust.toml until session 9
    with pytest.raises(ValueError, match="xy_brake_plan_hold"):
        S8_R0.replace(xy_brake_plan_hold=0.5)


def _fly(gains, z_brake_m_s2=2.0, seconds=5.0, target=(10.0, 10.0, 10.0), late_m_s=LATE_M_S):
    """(raw rx peak - target x [m], a_brake per tick while z moves) of a scripted vehicle: x/y exactly on the raw
    reference, z exactly on the vertical reference until that brakes below late_m_s, then braking its last climb at
    z_brake_m_s2 (below the reference's 4.7: it passes the target) and back to it."""
    ctl = SMCController(AF, gains, 250.0)
    state = [0.0] * 12
    ctl.start(state, target, 0.0)
    ctl.obs_tr.correct = lambda s: (1.0, 0.0, 0.0)          # a perfect estimator: the reference's arithmetic alone
    seen = []
    step = ctl.shape_xy.step

    def spy(tx, ty, a_lim=None, a_brake=None):
        z_moving = abs(ctl.shape_z.v) > 1e-3 or abs(target[2] - ctl.shape_z.r) > 1e-3
        if z_moving:
            seen.append(a_brake)
        return step(tx, ty, a_lim, a_brake)
    ctl.shape_xy.step = spy
    z, vz, peak, late = 0.0, 0.0, -np.inf, False
    for _ in range(int(seconds / DT)):
        state[8], state[9], state[10], state[11] = ctl.shape_xy.rx, ctl.shape_xy.vx, ctl.shape_xy.ry, ctl.shape_xy.vy
        state[6], state[7] = z, vz
        ctl.update_position(state)
        peak = max(peak, ctl.shape_xy.rx - target[0])
        shz = ctl.shape_z
        late = late or (shz.a < 0.0 and 0.0 < shz.v < late_m_s)
        if not late:                                         # on the vertical reference
            z, vz = shz.r, shz.v
            continue
        az = -z_brake_m_s2 if vz > 0.0 else -1.0 * (z - target[2]) - 2.0 * vz   # the last of the climb: slow braking
        vz += az * DT
        z += vz * DT
    return peak, np.array(seen)


def test_a_later_smaller_plan_overshoots_the_reference_and_the_hold_removes_it():
    off_peak, off_plan = _fly(S8_R0)
    on_peak, on_plan = _fly(S8_R0.replace(xy_brake_plan_hold=1.0))
    assert off_peak > 0.3, off_peak                             # > 3 % of the 10 m step: the plan fell mid-brake
    assert np.min(np.diff(off_plan)) < -0.3                      # ... by more than 0.3 m/s^2 in one tick
    assert on_peak < 0.1, on_peak                                # held: within 1 %
    assert np.all(np.diff(on_plan) >= -1e-12)                    # non-decreasing over the move
    assert on_plan[0] == pytest.approx(off_plan[0], rel=1e-12)   # the same plan to start with


def test_a_vehicle_that_brakes_as_planned_is_unchanged():
    """The vehicle flies its vertical reference: the plan never falls, so the hold changes nothing."""
    off_peak, off_plan = _fly(S8_R0, late_m_s=0.0)
    on_peak, on_plan = _fly(S8_R0.replace(xy_brake_plan_hold=1.0), late_m_s=0.0)
    assert np.all(np.diff(off_plan) >= -1e-9)
    assert off_peak < 0.1
    assert on_peak == off_peak
    assert on_plan == pytest.approx(off_plan, abs=1e-9)


def test_batch_equals_scalar_with_per_vehicle_values():
    """Two vehicles in one batch, the hold off and on (and a lighter airframe, S8_R0's reference), reproduce each
    scalar quadlink.sim.closedloop.simulate log (the tolerance of tests/test_laws.py)."""
    light = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 0.75, "motor_tau_s": 0.019})
    gs = [S8_R0, S8_R0.replace(xy_brake_plan_hold=1.0)]
    res = assert_batch_equals_scalar([AF, light], gs, (6.0, -4.0, 5.0), 3.0)
    assert np.isfinite(float(res.log[-1, 7, 1]))
