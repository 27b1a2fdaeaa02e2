"""Edge cases of the vertical plan's per-vehicle limits in control/budget.py (batch engine, per-vehicle gains).

cap_climb's descent share (brake_descent_margin_fraction r, docs/control.md 11.10) in a batch whose vehicles have r
partly 0 and no fixed descent braking (accel_max_z_brake_descent_m_s2 0 = the up limit, None in the shaper): the
vehicles with r = 0 keep the up limit, those with r > 0 brake at max(r (kappa_hat f_max - g), 0.5), and every vehicle
flies as it does alone (before: where(r > 0, share, None) raised a TypeError in the batch's first tick).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from batchcheck import assert_batch_equals_scalar
from quadlink.control import budget as budgets
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch

AF = load_airframe()
GZ = AF.gravity_m_s2
# S9_F (robust.toml of session 9, verbatim): the base these figures were measured on, whatever the default becomes
S9_F = load_gains(Path(__file__).resolve().parents[1] / "bench" / "gains_front" / "S9_F.toml")
NO_FIXED = S9_F.replace(accel_max_z_brake_descent_m_s2=0.0)
HEAVY = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.25})


def test_partly_off_share_without_a_fixed_value_per_tick(monkeypatch):
    """Per tick of a batch (r 0.3 / 0 / 0.3 heavy, a 3 m descent): the share where r > 0, the up limit (what None
    gives: a_max <= it) where r = 0."""
    seen, real = [], budgets.cap_climb

    def spy(ctl, f_max):
        out = real(ctl, f_max)
        seen.append((np.array(f_max, dtype=float), np.array(ctl.shape_z.a_brake_descent, dtype=float),
                     np.array(ctl.shape_z.a_max, dtype=float)))
        return out
    monkeypatch.setattr(budgets, "cap_climb", spy)
    gs = [NO_FIXED.replace(brake_descent_margin_fraction=r) for r in (0.3, 0.0, 0.3)]
    simulate_batch(Stacked.of([AF, AF, HEAVY]), Stacked.of(gs), (0.0, 0.0, -3.0), 2.0, model=Stacked.of([AF] * 3))
    f, b, a_max = (np.array(x) for x in zip(*seen))
    on = [0, 2]
    assert np.array_equal(b[:, on], np.maximum(0.3 * (f[:, on] - GZ), 0.5))
    assert np.all(b[:, 1] == NO_FIXED.accel_max_z_m_s2) and np.all(a_max[:, 1] <= b[:, 1])
    assert b[-1, 2] < b[-1, 0] - 0.5              # kappa_hat learned: the heavy vehicle's smaller margin, smaller share


def test_partly_off_share_without_a_fixed_value_batch_equals_scalar():
    assert_batch_equals_scalar([AF, AF, HEAVY], [NO_FIXED.replace(brake_descent_margin_fraction=r)
                                                 for r in (0.3, 0.0, 0.3)],
                               (1.0, -1.0, -3.0), 4.0, what="share partly off, no fixed descent braking: ")


def _held(monkeypatch, vz0, n=1):
    """WEAK (omega_max -10 %, the model airframe believed) started at vz0 [m/s] on a 3 m descent: per tick the
    shaper's held descent braking after its step and the capped up limit min(a_max, a_brake_descent) it saw."""
    from quadlink.control.reference import StepShaper
    from quadlink.sim.closedloop import hover_state
    rec, real = [], StepShaper.step

    def step(self, target):
        up_b = np.array(self._up_brake(self.a_max), dtype=float)
        out = real(self, target)
        rec.append((up_b, np.array(self.brake_up(), dtype=float)))
        return out
    monkeypatch.setattr(StepShaper, "step", step)
    x0 = hover_state()
    x0[7] = vz0
    weak = AF.__class__(**{**AF.__dict__, "mass_kg": 0.823, "omega_max_rad_s": AF.omega_max_rad_s * 0.9})
    simulate_batch(Stacked.of([weak] * n), S9_F, (0.0, 0.0, -3.0), 3.0, model=AF, x0=x0)
    up_b, held = (np.array(x) for x in zip(*rec))
    return up_b, held


def test_a_restart_mid_descent_holds_the_capped_braking(monkeypatch):
    """The held descent braking is the largest capped up limit of this descent so far (StepShaper.reset: nothing held
    at a restart). A start at vz = -1 cm/s (a hover's noise) held the uncapped accel_max_z_brake_descent_m_s2 (6.746)
    for the whole descent, where the share r (kappa_hat f_max - g) is ~2.5: the brake_descent_margin_fraction
    (docs/control.md 11.10) was lost on every restart that caught the vehicle sinking."""
    for vz0 in (-0.01, -1.0, 0.0):
        up_b, held = _held(monkeypatch, vz0)
        assert np.array_equal(held[:, 0], np.maximum.accumulate(up_b[:, 0])), vz0
        assert held.max() < 3.0 < S9_F.accel_max_z_brake_descent_m_s2
