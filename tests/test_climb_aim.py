"""A lagging climb's aim above its target (Gains.climb_lag_aim_fraction; control/climbaim.py, docs/control.md 11.19).

Closed form: a climb latched by climb_lag_brake aims its vertical plan at tz + f h (h the height to climb when the move
began, 0 for a descent) until the plan is RELEASE = 0.9 of the way to that aim above tz, then at tz for the rest of the
move; unlatched, f = 0 or a descent: tz. Batch == scalar per vehicle. Physics: the weak vehicles at issue 10's z p95
rank (seed 90210 runs 579 and 811, T/W 1.41 / 1.40) pass 0.98 D sooner and still stop inside the 2 % band; the nominal
step (never latched) flies bit for bit.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from quadlink.control import climbaim
from quadlink.control import reference as ref
from quadlink.core.ops import ARRAY, SCALAR
from quadlink.core.params import ParamError, load_airframe, load_gains
from quadlink.sim.batch import simulate_batch
from quadlink.sim.closedloop import LOG_COLUMNS
from quadlink.studies.montecarlo import Scenario, sample

AF = load_airframe()
BASE = load_gains("robust").replace(climb_lag_aim_fraction=0.0, rotor_ceiling_floor_fraction=0.0)   # off (robust.toml:
# 0.015 since session 16; the learned rotor ceiling, 0.9 since session 17, off: the aim alone)
DT = 1.0 / 250.0
VARY = (("mass", 0.3), ("inertia", 0.3), ("motor_tau", 0.02), ("omega_max", 0.1))


def _ctl(f, ops=SCALAR, latched=False, target=(0.0, 0.0, 10.0)):
    ctl = SimpleNamespace(ops=ops, dt=DT, climb_lag=(5.25, 1.5, True, 1.0), climb_lag_on=latched, target=target,
                          shape_z=SimpleNamespace(r=0.0))
    climbaim.setup(ctl, SimpleNamespace(climb_lag_aim_fraction=f))
    return ctl


def test_off_by_default_and_bad_values():
    assert all(load_gains(n).climb_lag_aim_fraction == 0.0 for n in ("paper", "tuned", "robust_inner"))
    assert load_gains("robust").climb_lag_aim_fraction == 0.015                  # robust.toml (S16_A)
    for bad in (-0.01, 0.6, float("nan")):
        with pytest.raises(ParamError):
            BASE.replace(climb_lag_aim_fraction=bad)
    ctl = _ctl(0.0, latched=True)
    assert ctl.climb_aim is None and climbaim.target_z(ctl, 10.0, 0.0) == 10.0
    ctl = _ctl(0.02, latched=True)
    ctl.climb_lag = None                                  # no climb-lag latch to act on: off
    climbaim.setup(ctl, SimpleNamespace(climb_lag_aim_fraction=0.02))
    assert ctl.climb_aim is None


def test_the_aim_in_closed_form():
    f, z0, tz = 0.015, 2.0, 10.0
    ctl = _ctl(f)
    assert climbaim.target_z(ctl, tz, z0) == tz                           # not latched (yet)
    ctl.climb_lag_on = True
    h = f * (tz - z0)                                                     # 0.12 m: the height to go when the move began
    assert climbaim.target_z(ctl, tz, 5.0) == pytest.approx(tz + h, abs=1e-12)
    ctl.shape_z.r = tz + 0.9 * h - 1e-9                                   # not yet 0.9 of the way above tz
    assert climbaim.target_z(ctl, tz, 9.9) == pytest.approx(tz + h, abs=1e-12)
    ctl.shape_z.r += 2e-9                                                 # there: released, the aim returns to tz
    n = int(round(0.5 / DT))                                             # linearly over RETURN_S = 0.5 s
    got = [climbaim.target_z(ctl, tz, 9.9) for _ in range(n + 5)]
    want = [tz + h * max(1.0 - (k + 1) * DT / 0.5, 0.0) for k in range(n + 5)]
    assert got == pytest.approx(want, abs=1e-9)
    assert got[-1] == tz
    ctl.shape_z.r = 9.0                                                   # for the rest of the move
    assert climbaim.target_z(ctl, tz, 9.9) == tz
    ctl.target = (0.0, 0.0, 4.0)                                          # a new move, a descent: h = 0
    ctl.shape_z.r = 10.0
    assert climbaim.target_z(ctl, 4.0, 10.0) == 4.0
    ctl.target = (0.0, 0.0, 12.0)                                         # a new climb: aimed again
    assert climbaim.target_z(ctl, 12.0, 4.0) == pytest.approx(12.0 + f * 8.0, abs=1e-12)


def test_batch_equals_scalar_per_vehicle():
    f = np.array([0.0, 0.015, 0.02, 0.015])
    latched = np.array([True, True, False, True])
    z0 = np.array([0.0, 1.0, 0.0, 12.0])                                  # the last one descends
    ctl = _ctl(f, ops=ARRAY, latched=latched)
    ctl.shape_z.r = np.zeros(4)
    scal = [_ctl(float(fi), latched=bool(li)) for fi, li in zip(f, latched)]
    for r in (0.0, 10.1, 10.2, 5.0, 5.0, 10.3):
        ctl.shape_z.r = np.full(4, r)
        got = climbaim.target_z(ctl, np.full(4, 10.0), z0)
        for i, c in enumerate(scal):
            c.shape_z.r = r
            assert got[i] == pytest.approx(climbaim.target_z(c, 10.0, float(z0[i])), abs=1e-12)


def _fly(run, g, seed=90210):
    sc = Scenario(airframe=AF, gains=g, vary=VARY, wind_mean_m_s=3.0, wind_gust_m_s=1.0, seed=seed)
    plant, wind, params = sample(sc, run, run + 1)
    return simulate_batch(plant, g, (10.0, 10.0, 10.0), 6.0, model=sc.airframe, wind=wind, hold_s=sc.hold_s,
                          record=True), params


@pytest.mark.parametrize("run", [579, 811])
def test_the_weak_vehicles_pass_the_band_sooner_and_stop_inside_it(run, monkeypatch):
    """90210's p95-rank vehicles: z 2.871 / 2.869 s off; with f = 0.015 the raw plan peaks at tz + f h (h = 10 m, to
    RELEASE's tenth), the vehicle passes 9.8 m >= 0.04 s sooner (2.820 / 2.807 s), its apex stays below 1.02 D, x/y
    settles at most 0.06 s later (#811 x / y 4.094 / 3.986 -> 4.140 / 4.039 s: the aim's 0.5 s return keeps z moving for
    x/y's plan)."""
    on_g = BASE.replace(climb_lag_aim_fraction=0.015)
    off, prm = _fly(run, BASE)
    assert prm["thrust_to_weight"][0] < 1.42
    step, peak = ref.StepShaper.step, []

    def rec(self, target_z):
        peak.append(float(np.max(self.r)))
        return step(self, target_z)
    monkeypatch.setattr(ref.StepShaper, "step", rec)
    on, _ = _fly(run, on_g)
    assert 10.0 + climbaim.RELEASE * 0.15 <= max(peak) <= 10.15 + 1e-9
    assert on.settling_s["z"][0] < off.settling_s["z"][0] - 0.04
    z = on.log[:, LOG_COLUMNS.index("z"), 0]
    assert np.max(z) < 10.2 and on.overshoot_pct["z"][0] < 1.5
    for ax in "xy":
        assert on.settling_s[ax][0] < off.settling_s[ax][0] + 0.06


def test_the_nominal_step_is_not_latched_and_flies_bit_for_bit():
    off, on = (simulate_batch(AF, g, (10.0, 10.0, 10.0), 6.0, model=AF, record=True)
               for g in (BASE, BASE.replace(climb_lag_aim_fraction=0.02)))
    assert np.array_equal(off.log, on.log)


def test_what_it_costs_the_heavy_row():
    """Row C (--vary mass=0.4,inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 5,2) @42 run 472 (0.857 kg, T/W 1.34, wind
    (4.83, -1.29) m/s), the row's worst with the default: x 3.61 % past off (S15_WP), 4.67 % with the aim -- under the
    issue's 5 % max, converged."""
    g_on = BASE.replace(climb_lag_aim_fraction=0.015)                   # S16_A (robust.toml without the rotor ceiling)
    sc = Scenario(airframe=AF, gains=g_on, vary=(("mass", 0.4), ("inertia", 0.3), ("motor_tau", 0.02),
                                                 ("omega_max", 0.1)), wind_mean_m_s=5.0, wind_gust_m_s=2.0, seed=42)
    plant, wind, params = sample(sc, 472, 473)
    assert params["mass_kg"][0] == pytest.approx(0.857, abs=1e-3)
    off, on = (simulate_batch(plant, g, (10.0, 10.0, 10.0), 10.0, model=sc.airframe, wind=wind, hold_s=1.0)
               for g in (BASE, g_on))
    assert off.overshoot_pct["x"][0] == pytest.approx(3.61, abs=0.01)
    assert on.overshoot_pct["x"][0] == pytest.approx(4.67, abs=0.01) and on.overshoot_pct["y"][0] < 5.0
    assert bool(on.converged[0]) and on.settling_s["z"][0] < off.settling_s["z"][0]
