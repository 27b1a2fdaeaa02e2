"""The vertical plan governor (Gains.z_plan_lead_max_m, z_plan_lead_max_m_s; reference.StepShaper.govern,
docs/control.md 11.7): while the vertical plan moves, its raw state leads the vehicle by at most that height and speed.

* Closed form on the shaper alone: a "vehicle" that climbs at a constant 3 m/s^2 under a plan of 9 m/s^2. Ungoverned,
  the plan's lead is (9 - 3) t^2 / 2 (1.92 m at 0.8 s); governed, its speed lead is V and its height lead L, to a tick
  (each bound alone too), and the mirror image on a descent. A governor that does nothing fails all of them.
* Physics, closed loop: a heavy vehicle with slow rotors and a plant drag the plan does not know lags its ungoverned
  plan by metres; governed, its plan stays within L of it at every tick.
* 0 = off: the plan is bit-identical; batch == scalar with one vehicle off and one on.
"""
from __future__ import annotations

from pathlib import Path
import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control import reference as ref
from quadlink.control.reference import StepShaper
from quadlink.core.ops import ARRAY
from quadlink.core.params import Gains, load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch

AF = load_airframe()
# S6, robust.toml until session 9 (bench/gains_front/S6.toml, verbatim): the base these tests were built on
ROBUST = load_gains(Path(__file__).resolve().parents[1] / "bench" / "gains_front" / "S6.toml")
DT = 1.0 / 250.0


def test_off_by_default():
    for name in ("z_plan_lead_max_m", "z_plan_lead_max_m_s"):
        assert Gains.__dataclass_fields__[name].default == 0.0
        assert getattr(ROBUST, name) == 0.0


def _climb_against(a_vehicle, lead_m, lead_m_s, seconds=0.8, sign=1.0, ops=None):
    """Raw plan state (r, v) after `seconds` of governing against a vehicle at constant acceleration a_vehicle."""
    sh = StepShaper(14.0, 9.0, DT, smooth_s=0.126, a_max_neg=9.0) if ops is None else \
        StepShaper(14.0, 9.0, DT, ops=ops, smooth_s=0.126, a_max_neg=9.0)
    sh.reset(0.0 if ops is None else np.zeros(2))
    worst = (0.0, 0.0)
    for k in range(int(round(seconds / DT))):
        t = k * DT
        z, vz = sign * 0.5 * a_vehicle * t * t, sign * a_vehicle * t
        if lead_m or lead_m_s:
            sh.govern(z, vz, lead_m, lead_m_s)
        sh.step(sign * 30.0)
        t1 = t + DT
        z1, vz1 = sign * 0.5 * a_vehicle * t1 * t1, sign * a_vehicle * t1
        worst = (max(worst[0], float(np.max(sign * (sh.r - z1)))), max(worst[1], float(np.max(sign * (sh.v - vz1)))))
    t = round(seconds / DT) * DT
    return sh.r, sh.v, 0.5 * a_vehicle * t * t, a_vehicle * t, worst


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_lead_closed_form(sign):
    a_v, L, V = 3.0, 0.5, 1.0
    r, v, z, vz, _ = _climb_against(a_v, 0.0, 0.0, sign=sign)
    t = 0.8
    assert sign * r - z == pytest.approx(0.5 * (9.0 - a_v) * t * t, abs=0.03)     # ungoverned: the plan runs away
    assert sign * v - vz == pytest.approx((9.0 - a_v) * t, abs=0.03)
    r, v, z, vz, worst = _climb_against(a_v, L, V, sign=sign)
    # governed: both bounds active at 0.8 s; within a tick of plan motion at any time
    assert sign * r - z == pytest.approx(L, abs=abs(v) * DT + 0.01)
    assert sign * v - vz == pytest.approx(V, abs=9.0 * DT + 1e-9)
    assert worst[0] <= L + abs(v) * DT + 1e-9 and worst[1] <= V + 9.0 * DT + 1e-9


def test_each_bound_alone():
    a_v = 3.0
    r, v, z, vz, _ = _climb_against(a_v, 0.0, 0.4)            # speed only: the height lead grows at 0.4 m/s
    assert v - vz == pytest.approx(0.4, abs=9.0 * DT + 1e-9)
    t0 = 0.4 / (9.0 - a_v)                                   # when the speed bound starts to act
    assert r - z == pytest.approx(0.5 * (9.0 - a_v) * t0 * t0 + 0.4 * (0.8 - t0), abs=0.01)
    r, v, z, vz, _ = _climb_against(a_v, 0.5, 0.0)            # height only
    assert r - z == pytest.approx(0.5, abs=abs(v) * DT + 0.01)


def test_per_vehicle_equals_float():
    """A batch with one vehicle off and one on reproduces each float shaper."""
    sh = StepShaper(14.0, 9.0, DT, ops=ARRAY, smooth_s=0.126, a_max_neg=4.7)
    sh.reset(np.zeros(2))
    fl = [StepShaper(14.0, 9.0, DT, smooth_s=0.126, a_max_neg=4.7) for _ in range(2)]
    for s in fl:
        s.reset(0.0)
    lm, lv = np.array([0.0, 0.6]), np.array([0.0, 0.5])
    for k in range(500):
        t = k * DT
        z, vz = 0.5 * 3.0 * t * t, 3.0 * t
        sh.govern(z, vz, lm, lv)
        got = sh.step(np.full(2, 10.0))
        for j, s in enumerate(fl):
            if lm[j] or lv[j]:
                s.govern(z, vz, float(lm[j]), float(lv[j]))
            want = s.step(10.0)
            for a, b in zip(got, want):
                assert a[j] == pytest.approx(b, rel=1e-12, abs=1e-12)


def _heavy(n=1):
    """T/W 1.30 (mass x1.25, w_max x0.9), 15 ms rotor lag, 0.15 N s/m drag: the plan believes none of it."""
    return Stacked.broadcast(AF, n, mass_kg=np.full(n, AF.mass_kg * 1.25),
                             omega_max_rad_s=np.full(n, AF.omega_max_rad_s * 0.9), motor_tau_s=np.full(n, 0.015),
                             linear_drag_N_s_m=np.full(n, 0.15))


def _fly_recording_lead(gains, target=(10.0, 10.0, 10.0), seconds=6.0):
    leads = []
    ss = ref.StepShaper.step

    def step(self, tz):
        out = ss(self, tz)
        leads.append(np.array(self.r, dtype=float).copy())
        return out
    ref.StepShaper.step = step
    try:
        res = simulate_batch(_heavy(), gains, target, seconds, model=AF, record=True)
    finally:
        ref.StepShaper.step = ss
    z = res.log[:, 7, 0]
    r = np.array(leads).reshape(-1)[:len(z)]
    return res, r[1:] - z[:-1]              # the plan after tick k against the height it was governed with


def test_a_lagging_vehicle_carries_its_plan():
    """Closed loop on the batch engine, the vehicle slower than its plan (the Monte Carlo's weak vehicles)."""
    off, lead_off = _fly_recording_lead(ROBUST)
    assert lead_off.max() > 1.5                                   # ungoverned: metres behind its plan
    g = ROBUST.replace(z_plan_lead_max_m=0.8, z_plan_lead_max_m_s=0.8)
    on, lead_on = _fly_recording_lead(g)
    assert lead_on.max() <= 0.8 + 14.0 * DT + 0.02
    assert on.converged[0] and off.converged[0]
    assert on.overshoot_pct["z"][0] < 1.0
    assert on.settling_s["z"][0] < off.settling_s["z"][0] - 0.2      # it brakes where it can stop: z sooner


def test_off_is_bit_identical():
    a = simulate_batch(_heavy(), ROBUST, (10.0, 10.0, 10.0), 3.0, model=AF, record=True)
    b = simulate_batch(_heavy(), ROBUST.replace(z_plan_lead_max_m=0.0, z_plan_lead_max_m_s=0.0), (10.0, 10.0, 10.0),
                       3.0, model=AF, record=True)
    assert np.array_equal(a.log, b.log, equal_nan=True)


def test_batch_equals_scalar_one_off_one_on():
    heavy = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.3, "motor_tau_s": 0.01})
    gs = [ROBUST, ROBUST.replace(z_plan_lead_max_m=0.2, z_plan_lead_max_m_s=0.2)]   # small: acts on any climb
    assert_batch_equals_scalar([AF, heavy], gs, (6.0, -4.0, 5.0), 3.0)
