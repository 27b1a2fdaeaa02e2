"""The x/y braking plan waits on the vehicle's own vertical stop, and the vertical reference's final gain
(Gains.xy_brake_vehicle_z_factor, Gains.shaper_gain_z_1_s; docs/control.md 11.3): both off (0) by default.

* controller.stop_time: the vertical stop time of a state, in closed form (braking, cruise + braking, moving away).
* Physics: a heavy vehicle (mass x1.2-1.3, w_max x0.92-0.97, T/W 1.4-1.6) behind its climb, with the full after-z
  plan (xy_brake_after_z_fraction = 1), brakes x/y on the hover tilt room the plan promised only after its own
  vertical stop: overshoot 3.7 -> 0.8 % and 7.6 -> 2.8 %, settling sooner. Removing the mechanism (factor 0)
  brings the overshoot back -- the test fails.
* The vertical shaper's gain: k as asked (capped at 0.25 / tau), the default unchanged, no overshoot of the
  target, and the reference reaches the 2 % band sooner with the larger gain (less of the exponential tail).
* batch == scalar with per-vehicle values (one off, one on) in one batch.
"""

import math

from pathlib import Path

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control.controller import stop_time
from quadlink.control.reference import SHAPER_GAIN_1_S, StepShaper
from quadlink.core.ops import ARRAY
from quadlink.core.params import Gains, load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch

AF = load_airframe()
ROBUST = load_gains("robust")


def test_off_by_default():
    for name in ("xy_brake_vehicle_z_factor", "shaper_gain_z_1_s"):
        assert Gains.__dataclass_fields__[name].default == 0.0
        assert getattr(load_gains("paper"), name) == 0.0


@pytest.mark.parametrize("e, v, a, want", [
    (10.0, 4.0, 5.0, 4.0 / 5.0 + (10.0 - 16.0 / 10.0) / 4.0),     # cruise at 4 m/s, then brake
    (1.0, 4.0, 5.0, 4.0 / 5.0),                                   # the stop reaches the target: braking only
    (3.0, 0.1, 5.0, 0.1 / 5.0 + (3.0 - 0.001) / 0.5),             # nearly at rest: the rest at 0.5 m/s
    (2.0, -1.0, 5.0, 1.0 / 5.0 + (2.0 + 1.0 / 5.0) / 1.0),        # moving away: the stop, then the way back
    (-3.0, -2.0, 4.0, 2.0 / 4.0 + (3.0 - 4.0 / 8.0) / 2.0),       # a descent: the same, mirrored
])
def test_stop_time_closed_form(e, v, a, want):
    assert stop_time(e, v, a) == pytest.approx(want, rel=1e-12)
    got = stop_time(np.array([e, e]), np.array([v, v]), a, ARRAY)
    assert got == pytest.approx([want, want], rel=1e-12)


# (mass factor, w_max factor, extra motor lag [s]): heavy, rotors short of the model's w_max, T/W ~1.5 and ~1.4
HEAVY = ((1.3, 0.97, 0.01), (1.2, 0.92, 0.0))


# the mechanism was measured on R11 (robust.toml before session 6): the session-6 reference (tilt reserve, lagged x/y
# feedback) removes the overshoot this plan fixes, so the test keeps R11's gains
R11 = load_gains(Path(__file__).resolve().parents[1] / "bench" / "gains_front" / "R11.toml")


def _heavy_batch(factor):
    plant = Stacked.broadcast(AF, len(HEAVY), mass_kg=np.array([AF.mass_kg * m for m, _, _ in HEAVY]),
                              omega_max_rad_s=np.array([AF.omega_max_rad_s * w for _, w, _ in HEAVY]),
                              motor_tau_s=np.array([AF.motor_tau_s + t for _, _, t in HEAVY]))
    g = R11.replace(xy_brake_after_z_fraction=1.0, xy_brake_vehicle_z_factor=factor)
    return simulate_batch(plant, g, (10.0, 10.0, 10.0), 8.0, model=AF)


@pytest.mark.slow
def test_xy_plan_waits_for_the_vehicles_vertical_stop():
    """No wind: the overshoot is the x/y plan's, not a disturbance's. Without the vehicle's stop time the reference
    brakes x/y on the hover tilt room while the lagging vehicle still brakes its climb at low thrust."""
    off, on = _heavy_batch(0.0), _heavy_batch(1.5)
    for i, (bad_off, good_on) in enumerate(((3.0, 1.5), (6.0, 3.5))):
        for a in ("x", "y"):
            assert off.overshoot_pct[a][i] > bad_off, (i, a, off.overshoot_pct[a][i])
            assert on.overshoot_pct[a][i] < good_on, (i, a, on.overshoot_pct[a][i])
            assert on.settling_s[a][i] < off.settling_s[a][i] - 0.2
        assert on.converged[i] and off.converged[i]
        assert abs(on.settling_s["z"][i] - off.settling_s["z"][i]) < 0.05      # z is not what changed


def _shape(k, target=10.0, seconds=4.0, dt=1 / 250):
    sh = StepShaper(14.0, 9.0, dt, smooth_s=0.064, a_max_neg=5.3, gain_1_s=k)
    sh.reset(0.0)
    r = [sh.step(target)[0] for _ in range(int(seconds / dt))]
    return sh, np.array(r)


def test_vertical_shaper_gain():
    dt = 1 / 250
    assert _shape(None)[0].k == _shape(0.0)[0].k == SHAPER_GAIN_1_S      # 0 / None: the common default
    assert _shape(9.0)[0].k == 9.0
    assert _shape(30.0)[0].k == pytest.approx(0.25 / max(2 * dt, 0.02))   # capped: the discrete loop stays damped
    t_band = {}
    for k in (6.0, 12.0):
        _, r = _shape(k)
        assert r.max() <= 10.0 + 1e-9                                      # no overshoot of the target
        t_band[k] = dt * int(np.argmax(r >= 9.98))                        # within 2 cm
        assert r[-1] == pytest.approx(10.0, abs=1e-4)
    assert t_band[12.0] < t_band[6.0] - 0.05


def test_vertical_shaper_gain_per_vehicle_equals_float():
    k = np.array([0.0, 12.0])
    dt = 1 / 250
    arr = StepShaper(14.0, 9.0, dt, ops=ARRAY, smooth_s=0.064, a_max_neg=5.3, gain_1_s=k)
    arr.reset(np.zeros(2))
    flt = [StepShaper(14.0, 9.0, dt, smooth_s=0.064, a_max_neg=5.3, gain_1_s=float(kk)) for kk in k]
    for s in flt:
        s.reset(0.0)
    for _ in range(600):
        got = arr.step(np.full(2, 10.0))[0]
        for j, s in enumerate(flt):
            assert got[j] == pytest.approx(s.step(10.0)[0], rel=1e-12, abs=1e-12)


def test_batch_equals_scalar_with_per_vehicle_values():
    """Two vehicles, one off and one on (and a heavier airframe), in one batch reproduce each scalar
    quadlink.sim.closedloop.simulate log (the tolerance of tests/test_laws.py)."""
    heavy = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.3, "motor_tau_s": 0.01})
    afs = [AF, heavy]
    gs = [ROBUST.replace(xy_brake_after_z_fraction=0.6, thrust_ceiling_fraction=0.85),
          ROBUST.replace(xy_brake_after_z_fraction=0.6, xy_brake_vehicle_z_factor=1.5, shaper_gain_z_1_s=12.0,
                         thrust_ceiling_fraction=0.85)]
    target = (6.0, -4.0, 5.0)
    res = assert_batch_equals_scalar(afs, gs, target, 3.0)
    assert math.isfinite(float(res.log[-1, 7, 1]))
