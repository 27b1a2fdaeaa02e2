"""The climb's braking floor (Gains.brake_climb_floor_m_s2; budget.brake_climb_share, docs/control.md 11.7).

With brake_climb_margin_fraction r the climb brakes at r (kappa_hat f_max - g); before, a small margin (a weak vehicle)
was clipped up to the down limit only. With the floor F > 0 the held value is
    min(clip(r (f - g), F, accel_max_z_brake_climb), max(g - c f, accel_max_z_down)),
so a weak vehicle brakes its climb at F (its time-optimal stop is rotors off), a strong light one still keeps its
collective share. Closed forms for three vehicles, the physics (the weak vehicle's climb settles sooner), 0 = off
(the old closed form exactly), batch == scalar.
"""
from __future__ import annotations

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control import budget as budgets
from quadlink.core.params import Gains, load_airframe, load_gains
from quadlink.sim.closedloop import simulate

AF = load_airframe()
ROBUST = load_gains("robust")
HEAVY = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.3})
LIGHT = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 0.75})
G = ROBUST.replace(accel_max_z_brake_climb_m_s2=7.0, brake_climb_margin_fraction=0.555,
                   brake_climb_collective_fraction=0.2)


def test_off_by_default():
    assert Gains.__dataclass_fields__["brake_climb_floor_m_s2"].default == 0.0
    assert ROBUST.brake_climb_floor_m_s2 == 0.0


def _held(monkeypatch, af, g, target=(0.0, 0.0, 10.0)):
    """(held braking deceleration, estimated f at its first braking tick, the result)."""
    seen, real = [], budgets.brake_climb_share

    def spy(ctl, f_max):
        real(ctl, f_max)
        seen.append((float(ctl.brake_climb), float(ctl.shape_z.v), float(ctl.shape_z.a), float(f_max)))
    monkeypatch.setattr(budgets, "brake_climb_share", spy)
    res = simulate(af, g, target, 5.0)
    bc, v, a, f = np.array(seen).T
    braking = (v > 0) & (a < 0)
    first = int(np.argmax(braking))
    assert braking.sum() > 100 and np.all(bc[braking] == bc[first])          # held for the whole braking
    return bc[first], f[first - 1], res


@pytest.mark.parametrize("af", [AF, HEAVY, LIGHT], ids=["nominal", "heavy", "light"])
def test_held_value_closed_form(monkeypatch, af):
    gz, a_dn, fl = AF.gravity_m_s2, G.accel_max_z_down_m_s2, 6.5
    bc, f, _ = _held(monkeypatch, af, G.replace(brake_climb_floor_m_s2=fl))
    want = min(min(max(0.555 * (f - gz), fl), 7.0), max(gz - 0.2 * f, a_dn))
    assert bc == pytest.approx(want, rel=1e-12)
    bc0, f0, _ = _held(monkeypatch, af, G)                                      # off: the session-7 closed form
    assert bc0 == pytest.approx(min(max(min(0.555 * (f0 - gz), gz - 0.2 * f0), a_dn), 7.0), rel=1e-12)


def test_which_vehicle_brakes_how(monkeypatch):
    """nominal: share 5.5 -> floor 6.5 -> collective bound 9.81 - 0.2 x 19.7 = 5.87; heavy (margin 2.97): the floor 6.5
    (below its collective bound 6.77), before the down limit 4.7; light: its collective bound, the down limit."""
    g = G.replace(brake_climb_floor_m_s2=6.5)
    assert _held(monkeypatch, AF, g)[0] == pytest.approx(9.81 - 0.2 * AF.thrust_max_N / AF.mass_kg, rel=0.02)
    assert _held(monkeypatch, HEAVY, g)[0] == pytest.approx(6.5, rel=1e-12)
    assert _held(monkeypatch, HEAVY, G)[0] == G.accel_max_z_down_m_s2
    assert _held(monkeypatch, LIGHT, g)[0] == G.accel_max_z_down_m_s2


def test_the_weak_vehicles_climb_settles_sooner(monkeypatch):
    """Physics: the heavy vehicle's climb braked at 6.5 instead of 4.7 is shorter (bang-bang of (a_up, a_brake): 0.15 s
    and more on 10 m at its margin ~4.8 m/s^2), and stays inside the band (no overshoot beyond 2 %)."""
    *_, slow = _held(monkeypatch, HEAVY, G)
    *_, fast = _held(monkeypatch, HEAVY, G.replace(brake_climb_floor_m_s2=6.5))

    def settle(r, d=10.0):
        out = np.nonzero(np.abs(r.col("z") - d) > 0.02 * d)[0]
        return r.col("t")[out[-1] + 1]
    assert settle(fast) < settle(slow) - 0.15
    assert fast.col("z").max() <= 10.0 * 1.02


def test_batch_equals_scalar_one_off_one_on():
    gs = [G, G.replace(brake_climb_floor_m_s2=6.5)]
    assert_batch_equals_scalar([HEAVY, HEAVY], gs, (3.0, -2.0, 8.0), 3.0)
