"""The descent's braking as a share of the estimated up margin (Gains.brake_descent_margin_fraction; budget.cap_climb).

With an observer law and r > 0 a descent brakes at most max(r (kappa_hat f_max - g), 0.5) m/s^2 (and at most
accel_max_z_brake_descent_m_s2). The hover-point estimate kappa_hat cannot see an omega_max error (it shows only when
the rotors clip), so a vehicle whose true thrust ceiling is 0.81 x the model's (omega_max -10 %) braked at the believed
margin clips and passes its target; with r it stops inside the band. Closed forms of the held value and of the plan's
braking distance, 0 = off (the fixed value, bit for bit), batch == scalar.
"""
from __future__ import annotations

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control import budget as budgets
from quadlink.control.reference import StepShaper
from quadlink.core.params import Gains, ParamError, load_airframe, load_gains
from quadlink.sim.batch import simulate_batch
from quadlink.sim.closedloop import LOG_COLUMNS, simulate

AF = load_airframe()
ROBUST = load_gains("robust")
GZ = AF.gravity_m_s2
R = 0.3
G_OFF = ROBUST.replace(brake_descent_margin_fraction=0.0)
G_ON = ROBUST.replace(brake_descent_margin_fraction=R)
BD = ROBUST.accel_max_z_brake_descent_m_s2
# run 449 of the descent sweep: heavy (0.823 kg), omega_max -10 % (true thrust ceiling 0.81 x the model's)
WEAK = AF.__class__(**{**AF.__dict__, "mass_kg": 0.823, "omega_max_rad_s": AF.omega_max_rad_s * 0.9})


def test_off_by_default():
    assert Gains.__dataclass_fields__["brake_descent_margin_fraction"].default == 0.0
    with pytest.raises(ParamError, match="brake_descent_margin_fraction must be in"):
        ROBUST.replace(brake_descent_margin_fraction=1.5)


def _trace(monkeypatch, g, target=(0.0, 0.0, -4.0), af=AF, duration_s=5.0):
    """Per tick: (the estimated f_max the cap saw, shape_z.a_brake_descent after it)."""
    seen, real_cap = [], budgets.cap_climb

    def spy(ctl, f_max):
        out = real_cap(ctl, f_max)
        sz = ctl.shape_z
        seen.append([float(f_max), np.nan if sz.a_brake_descent is None else float(sz.a_brake_descent)])
        return out
    monkeypatch.setattr(budgets, "cap_climb", spy)
    res = simulate(af, g, target, duration_s)
    return np.array(seen), res


def test_held_value_closed_form(monkeypatch):
    """Every tick: min(max(r (f - g), 0.5), accel_max_z_brake_descent); off: the fixed value."""
    tr, _ = _trace(monkeypatch, G_ON)
    f, b = tr.T
    assert np.allclose(b, np.minimum(np.maximum(R * (f - GZ), 0.5), BD), rtol=1e-12, atol=0)
    assert b.max() < BD - 3.0                     # the nominal's margin ~9.9: r x it = ~3 < 6.746
    tr0, _ = _trace(monkeypatch, G_OFF)
    assert np.all(tr0[:, 1] == BD)


def test_small_margin_keeps_the_floor(monkeypatch):
    """A heavy vehicle (T/W 1.26, margin ~2.5 m/s^2) with r = 0.15: r x its margin 0.37 < 0.5 -> brakes at 0.5."""
    heavy = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.6})
    tr, res = _trace(monkeypatch, G_ON.replace(brake_descent_margin_fraction=0.15), (0.0, 0.0, -1.0), heavy, 8.0)
    f, b = tr.T
    assert np.all(0.15 * (f - GZ) < 0.5) and np.all(b == 0.5)
    assert res.col("z").min() > -1.02


def test_braking_distance_closed_form(monkeypatch):
    """The plan of a 4 m descent brakes at the held b = r (f - g): from the tick it starts braking at speed v0 it
    covers v0^2 / (2 b) + b / (2 k^2) (the sqrt curve plus its linear end) + v0 tau (the look-ahead) to the target."""
    rec, real_step = [], StepShaper.step

    def spy(self, target):
        out = real_step(self, target)
        if target == -4.0:
            rec.append((self.r, self.v, self.a, self.k, self.tau, self.brake_up()))
        return out
    monkeypatch.setattr(StepShaper, "step", spy)
    simulate(AF, G_ON, (0.0, 0.0, -4.0), 5.0)
    r, v, a, k, tau, b = np.array(rec).T
    first = int(np.argmax((v < 0) & (a > 0)))                 # the braking's first tick (after the cruise)
    assert a[first:].max() == pytest.approx(b[first], rel=1e-9)  # never harder than the held share
    bb, v0 = b[first], -v[first - 1]
    want = v0 * v0 / (2 * bb) + bb / (2 * k[0] ** 2) + v0 * tau[0]
    assert r[first - 1] - (-4.0) == pytest.approx(want, rel=0.05)
    assert bb == pytest.approx(R * (19.7 - GZ), rel=0.03)       # the nominal: kappa_hat ~1, f_max 19.7 m/s^2


def _fly(g):
    """z [m] per tick of WEAK flying a 3 m descent, the controller believing the model airframe."""
    res = simulate_batch(WEAK, g, (0.0, 0.0, -3.0), 6.0, model=AF, record=True)
    z = res.log[:, LOG_COLUMNS.index("z"), 0]
    return z


def test_weak_ceiling_stops_inside_the_band():
    """Physics: the vehicle believes the model's ceiling (19.7 m/s^2 x kappa_hat 0.79 = 15.6) but has 12.75: braked at
    the believed margin its rotors clip and z passes -3 m by > 10 %; with r = 0.3 it stops inside the 2 % band."""
    z_off, z_on = _fly(G_OFF), _fly(G_ON)
    assert z_off.min() < -3.0 * 1.10
    assert z_on.min() > -3.0 * 1.02
    assert abs(z_on[-1] + 3.0) < 0.06                           # and it arrives


def test_batch_equals_scalar():
    heavy = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.2})
    assert_batch_equals_scalar([AF, heavy, AF], [G_ON, G_ON.replace(brake_descent_margin_fraction=0.5), G_OFF],
                               (1.0, -1.0, -3.0), 4.0, what="brake_descent_margin_fraction: ")
