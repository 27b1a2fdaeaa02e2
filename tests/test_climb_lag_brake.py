"""A climb the vehicle lags from its start brakes harder (Gains.climb_lag_brake_m_s2 F, climb_lag_latch_m_s S;
budget.climb_lag_brake, docs/control.md 11.12).

With an observer law, a vehicle whose z sliding variable s8 falls below -S while its vertical plan climbs, within the
move's first budget.CLIMB_LAG_WINDOW_S, is latched for the move and its plan brakes the climb at F instead of the down
limit (accel_max_z_down_m_s2). The vehicle of issue 10's z tail (90210#44: 0.819 kg, T/W 1.44, the controller
believing the model airframe) latches by 0.3 s and settles its 10 m climb sooner; the nominal vehicle follows its plan,
never latches and flies bit for bit as with the field off. Closed forms of the latch, its window, the hold while the
plan brakes and the new move; batch == scalar.
"""
from __future__ import annotations

from types import SimpleNamespace

from pathlib import Path

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control import budget as budgets
from quadlink.control.reference import StepShaper
from quadlink.core.ops import ARRAY, SCALAR
from quadlink.core.params import Gains, ParamError, load_airframe, load_gains
from quadlink.sim.batch import simulate_batch
from quadlink.sim.closedloop import simulate

AF = load_airframe()
F = 5.5
# S9_F (robust.toml of session 9, verbatim): the base these figures were measured on, whatever the default becomes
S9_F = load_gains(Path(__file__).resolve().parents[1] / "bench" / "gains_front" / "S9_F.toml")
G_OFF = S9_F.replace(climb_lag_brake_m_s2=0.0)
G_ON = G_OFF.replace(climb_lag_brake_m_s2=F)
# 90210#44 of the Monte Carlo, without its wind and motor lag: heavy, its omega_max 5 % below the model's
WEAK = AF.__class__(**{**AF.__dict__, "mass_kg": 0.819, "omega_max_rad_s": AF.omega_max_rad_s * 0.95})
STEP = (10.0, 10.0, 10.0)


def test_off_by_default_and_bad_values():
    assert Gains.__dataclass_fields__["climb_lag_brake_m_s2"].default == 0.0
    with pytest.raises(ParamError, match="climb_lag_brake_m_s2"):
        G_OFF.replace(climb_lag_brake_m_s2=-1.0)
    with pytest.raises(ParamError, match="climb_lag_latch_m_s"):
        G_OFF.replace(climb_lag_latch_m_s=float("nan"))
    with pytest.raises(ParamError, match="climb_lag_xy_share"):
        G_OFF.replace(climb_lag_xy_share=1.5)


def _plan(monkeypatch, g):
    """Fly WEAK on STEP (model = the airframe): per tick the vertical plan's (v, a) and the latch with its time."""
    rec, lat, real_step, real_cap = [], [], StepShaper.step, budgets.climb_lag_brake

    def step(self, target):
        out = real_step(self, target)
        rec.append((float(self.v[0]), float(self.a[0])))
        return out

    def cap(ctl):
        real_cap(ctl)
        if ctl.climb_lag is not None:
            lat.append((ctl.climb_lag_t, bool(ctl.climb_lag_on[0])))
    monkeypatch.setattr(StepShaper, "step", step)
    monkeypatch.setattr(budgets, "climb_lag_brake", cap)
    res = simulate_batch(WEAK, g, STEP, 6.0, model=AF)
    return np.array(rec), lat, res


def test_the_lagging_vehicle_latches_early_and_its_plan_brakes_at_f(monkeypatch):
    rec, lat, res_on = _plan(monkeypatch, G_ON)
    first = next(t for t, on in lat if on)
    assert first <= budgets.CLIMB_LAG_WINDOW_S
    v, a = rec.T
    assert a[v > 0].min() == pytest.approx(-F, abs=1e-12)          # the climb's braking is F, never harder
    rec0, lat0, res_off = _plan(monkeypatch, G_OFF)
    assert lat0 == []
    assert rec0[rec0[:, 0] > 0, 1].min() == pytest.approx(-G_OFF.accel_max_z_down_m_s2, abs=1e-12)
    # physics: it climbs longer and settles its 10 m sooner (2.69 -> 2.62 s); x/y no later, nothing overshoots
    assert res_on.settling_s["z"][0] < res_off.settling_s["z"][0] - 0.05
    for ax in "xy":
        assert res_on.settling_s[ax][0] <= res_off.settling_s[ax][0] + 0.005
    assert max(res_on.overshoot_pct[ax][0] for ax in "xyz") < 0.5


def test_a_vehicle_that_follows_its_plan_is_untouched():
    """The nominal vehicle (and a strong light one) never lags 0.5 m/s: every log column equal, bit for bit."""
    light = AF.__class__(**{**AF.__dict__, "mass_kg": 0.5})
    for af in (AF, light):
        on, off = simulate(af, G_ON, STEP, 5.0).log, simulate(af, G_OFF, STEP, 5.0).log
        assert np.array_equal(on, off)


def _stub(ops, v, r, a, s8, target, n=None, c_xy=0.0):
    arr = (lambda x: np.full(n, x, dtype=float)) if n else (lambda x: x)
    return SimpleNamespace(ops=ops, climb_lag=(F, 0.5, True if n is None else np.full(n, True), c_xy), climb_lag_xy=None,
                           climb_lag_target=None, climb_lag_bc=None, target=target, s=(0.0, 0.0, 0.0, arr(s8), 0.0, 0.0), dt=0.004,
                           brake_climb=None, accel_z_down=4.7,
                           shape_z=SimpleNamespace(v=arr(v), r=arr(r), a=arr(a), a_brake_climb=None))


@pytest.mark.parametrize("n", [None, 3])
def test_latch_window_hold_and_new_move(n):
    """Closed form on a scripted controller (scalar and a 3-vehicle batch): latched only by a climbing plan, a lag
    beyond S and inside the window; the braking value does not change while the plan brakes a climb; a new target
    is a new move."""
    ops = SCALAR if n is None else ARRAY
    val = (lambda x: x) if n is None else (lambda x: float(np.unique(x)[0]))
    ctl = _stub(ops, v=1.0, r=0.0, a=2.0, s8=-0.4, target=(0.0, 0.0, 10.0), n=n)
    budgets.climb_lag_brake(ctl)
    assert val(ctl.shape_z.a_brake_climb if ctl.shape_z.a_brake_climb is not None else 4.7) == 4.7  # -0.4 > -0.5
    ctl.s = (0.0, 0.0, 0.0, ctl.s[3] * 0 - 0.6, 0.0, 0.0)
    budgets.climb_lag_brake(ctl)
    assert val(ctl.shape_z.a_brake_climb) == F
    ctl.shape_z.a = ctl.shape_z.a * 0 - 3.0                       # braking the climb: held
    ctl.target = tuple([0.0, 0.0, 10.0])                          # a new move (a new tuple), s8 fine now
    ctl.s = (0.0, 0.0, 0.0, ctl.s[3] * 0, 0.0, 0.0)
    budgets.climb_lag_brake(ctl)
    assert val(ctl.shape_z.a_brake_climb) == F
    ctl.shape_z.a = ctl.shape_z.a * 0 + 1.0                       # the braking over: the new move's value
    budgets.climb_lag_brake(ctl)
    got = ctl.shape_z.a_brake_climb
    assert got is None if n is None else val(got) == 4.7
    k_window = int(budgets.CLIMB_LAG_WINDOW_S / ctl.dt)
    for k in range(k_window + 10):                                # past the window a lag latches nothing
        ctl.s = (0.0, 0.0, 0.0, ctl.s[3] * 0 - 2.0, 0.0, 0.0) if k > k_window + 2 else ctl.s
        budgets.climb_lag_brake(ctl)
    got = ctl.shape_z.a_brake_climb
    assert got is None if n is None else val(got) == 4.7
    ctl.target = (0.0, 0.0, -10.0)                                # a descent's plan (target below) never latches
    ctl.s = (0.0, 0.0, 0.0, ctl.s[3] * 0 - 2.0, 0.0, 0.0)
    budgets.climb_lag_brake(ctl)
    got = ctl.shape_z.a_brake_climb
    assert got is None if n is None else val(got) == 4.7


@pytest.mark.parametrize("n", [None, 3])
@pytest.mark.parametrize("c_xy", [0.0, 0.5, 1.0])
def test_the_x_y_plan_share(n, c_xy):
    """low_z (the x/y plan's climb braking: its worst case, the after-z plan) of a latched vehicle is the down limit +
    c (F - it); unlatched, or c = 0: the down limit, the x/y plan as before."""
    ops = SCALAR if n is None else ARRAY
    ctl = _stub(ops, v=1.0, r=0.0, a=2.0, s8=-0.4, target=(0.0, 0.0, 10.0), n=n, c_xy=c_xy)
    budgets.climb_lag_brake(ctl)
    assert np.all(budgets.low_z(ctl, True) == 4.7)
    ctl.s = (0.0, 0.0, 0.0, ctl.s[3] * 0 - 0.6, 0.0, 0.0)
    budgets.climb_lag_brake(ctl)
    assert np.all(budgets.low_z(ctl, True) == pytest.approx(4.7 + c_xy * (F - 4.7), abs=1e-12))
    assert (ctl.climb_lag_xy is None) == (c_xy == 0.0)


def test_batch_equals_scalar():
    """A latch threshold small enough that the scalar flights latch too (they know their plant: s8 ~ -5 mm/s)."""
    low = G_ON.replace(climb_lag_latch_m_s=0.001)
    heavy = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.3})
    assert_batch_equals_scalar([AF, heavy, heavy, heavy], [low, low, G_OFF, low.replace(climb_lag_xy_share=1.0)],
                               (2.0, -1.0, 6.0), 4.0, what="climb_lag_brake: ")
