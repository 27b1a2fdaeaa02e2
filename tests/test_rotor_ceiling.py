"""The vehicle's rotor ceiling learned in flight for the mixer (Gains.rotor_ceiling_floor_fraction; control/rotorceiling.py,
docs/control.md 11.20).

Closed form: on a tick whose mix at w_hat had a rotor at w_hat, w_hat / w_max comes down by dt RATE (s_att - S_DEAD)+,
never below the floor c, and not at all on unsaturated ticks; the wrench sent is that of the rotor speeds mixed at w_hat
(attitude priority): every rotor <= w_hat once the model's mixer gives them back, the roll/pitch torques kept, the
collective cut; below the ceiling the wrench is the command. Batch == scalar. Physics: a vehicle whose rotors top out at
0.9 w_max learns a ceiling that comes down to it from above (never more than 2 % below it); a strong vehicle (rotors
above the model's) keeps ~w_max; off (c = 0): bit for bit.
"""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from quadlink.control import rotorceiling as rc
from quadlink.core.mixer import mix
from quadlink.core.model import coefficients
from quadlink.core.ops import ARRAY, SCALAR
from quadlink.core.params import ParamError, load_airframe, load_gains
from quadlink.sim.batch import simulate_batch
from quadlink.studies.montecarlo import Scenario, sample

AF = load_airframe()
C = coefficients(AF)
BASE = load_gains("robust").replace(rotor_ceiling_floor_fraction=0.0)   # off (robust.toml has 0.9 since session 17)
DT = 1.0 / 250.0
VARY = (("mass", 0.3), ("inertia", 0.3), ("motor_tau", 0.02), ("omega_max", 0.1))


def _ctl(c, ops=SCALAR, q=1.0, sat=False, s=(0.0, 0.0)):
    ctl = SimpleNamespace(ops=ops, dt=DT, c=C, observe=True, output="wrench", s=(s[0], s[1], 0.0, 0.0, 0.0, 0.0))
    rc.setup(ctl, SimpleNamespace(rotor_ceiling_floor_fraction=c))
    ctl.rotor_q, ctl.rotor_sat = q, sat
    return ctl


def _wrench(w):
    """(U1..U4) of rotor speeds w (eqs 19-20)."""
    W = [x * x for x in w]
    b, bl, d = C.thrust_coeff_N_s2, C.thrust_coeff_N_s2 * C.arm_length_m, C.drag_coeff_N_m_s2
    return b * sum(W), bl * (W[3] - W[1]), bl * (W[2] - W[0]), d * (W[0] + W[2] - W[1] - W[3])


def test_off_by_default_and_bad_values():
    assert all(load_gains(n).rotor_ceiling_floor_fraction == 0.0 for n in ("paper", "tuned", "robust_inner"))
    assert load_gains("robust").rotor_ceiling_floor_fraction == 0.9                # robust.toml (S17_R)
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ParamError):
            BASE.replace(rotor_ceiling_floor_fraction=bad)
    assert _ctl(0.0).rotor_ceiling is None
    ctl = SimpleNamespace(ops=SCALAR, dt=DT, c=C, observe=True, output="attitude")   # the autopilot mixes: off
    rc.setup(ctl, SimpleNamespace(rotor_ceiling_floor_fraction=0.9))
    assert ctl.rotor_ceiling is None
    u = (9.0, 0.1, -0.2, 0.01)
    assert rc.mixed(ctl, u) is u and rc.observe(ctl, 0.8) == 0.8


def test_the_estimate_in_closed_form():
    ctl = _ctl(0.9, q=1.0, sat=True, s=(0.1, -0.7))                        # s_att 0.7 rad/s on a saturated tick
    assert rc.observe(ctl, 0.83) == 0.83                                   # kappa_hat passes through
    assert ctl.rotor_q == pytest.approx(1.0 - DT * rc.RATE * (0.7 - rc.S_DEAD), abs=1e-15)
    q = ctl.rotor_q
    ctl.s = (0.2, rc.S_DEAD, 0, 0, 0, 0)                                   # within the dead zone: no drop
    rc.observe(ctl, 1.0)
    assert ctl.rotor_q == q
    ctl.s, ctl.rotor_sat = (2.0, 0.0, 0, 0, 0, 0), False                  # unsaturated: no drop however large s
    rc.observe(ctl, 1.0)
    assert ctl.rotor_q == q
    ctl.rotor_sat = True
    for _ in range(2000):                                                  # held: down to the floor, not below
        rc.observe(ctl, 1.0)
    assert ctl.rotor_q == 0.9


def test_the_mix_keeps_the_torque_and_cuts_the_collective():
    ctl = _ctl(0.8, q=0.9)
    w_hat = 0.9 * C.omega_max_rad_s
    u = (4.0 * C.thrust_coeff_N_s2 * C.omega_max_rad_s ** 2 * 0.98, 0.04, -0.03, 0.002)   # near the model's full thrust
    out = rc.mixed(ctl, u)
    w = mix(*out, C)                                                       # the model's mixer downstream
    assert max(w) <= w_hat * (1.0 + 1e-9) and max(w) >= w_hat * (1.0 - 1e-9)
    assert out[1] == pytest.approx(u[1], rel=1e-9) and out[2] == pytest.approx(u[2], rel=1e-9)   # roll/pitch kept
    assert out[0] < 4.0 * C.thrust_coeff_N_s2 * w_hat ** 2 < u[0]         # the collective gave way
    assert ctl.rotor_sat is True
    assert np.allclose(_wrench(w), out, rtol=1e-9, atol=1e-12)
    low = (0.5 * u[0], 0.04, -0.03, 0.002)                                 # below the ceiling: the command itself
    assert np.allclose(rc.mixed(ctl, low), low, rtol=1e-9, atol=1e-12) and ctl.rotor_sat is False


def test_batch_equals_scalar_per_vehicle():
    c = np.array([0.9, 0.85, 0.9])
    q0, sat = np.array([1.0, 0.95, 0.91]), np.array([True, True, False])
    s2, s4 = np.array([0.9, 0.1, 1.5]), np.array([0.2, -1.2, 0.0])
    ctl = _ctl(c, ops=ARRAY, q=q0, sat=sat, s=(s2, s4))
    ctl.c = dataclasses.replace(C, omega_max_rad_s=C.omega_max_rad_s + 0.0 * c)
    scal = [_ctl(float(c[i]), q=float(q0[i]), sat=bool(sat[i]), s=(float(s2[i]), float(s4[i]))) for i in range(3)]
    u = (np.array([8.0, 9.5, 5.0]), np.array([0.03, -0.05, 0.0]), np.array([0.0, 0.02, 0.01]), np.full(3, 0.001))
    for _ in range(200):
        rc.observe(ctl, 1.0)
        out = rc.mixed(ctl, u)
        for i, sc in enumerate(scal):
            rc.observe(sc, 1.0)
            o = rc.mixed(sc, tuple(float(x[i]) for x in u))
            assert ctl.rotor_q[i] == pytest.approx(sc.rotor_q, abs=1e-12)
            assert np.allclose([x[i] for x in out], o, rtol=1e-9, atol=1e-12)
            assert bool(ctl.rotor_sat[i]) == sc.rotor_sat


def _learned(plant, g, monkeypatch, duration_s=4.0, wind=None):
    q, observe = [], rc.observe

    def rec(ctl, kappa):
        out = observe(ctl, kappa)
        q.append(float(np.ravel(ctl.rotor_q)[0]))
        return out
    monkeypatch.setattr(rc, "observe", rec)
    res = simulate_batch(plant, g, (10.0, 10.0, 10.0), duration_s, model=AF, wind=wind)
    return np.array(q) * AF.omega_max_rad_s, res


@pytest.mark.parametrize("run", [881, 946])
def test_a_weak_vehicle_learns_its_ceiling_from_above(run, monkeypatch):
    """Issue 10's seed 90210: runs 881 (0.844 kg, T/W 1.26) and 946 (0.702 kg, T/W 1.51), rotors topping out at 288 rad/s
    (0.9 w_max), wind 3 m/s: w_hat comes down from 320 towards the true ceiling, ends within 2.5 % above it (289.9 /
    293.6 rad/s) and is never below it by more than 1 %."""
    sc = Scenario(airframe=AF, gains=BASE, vary=VARY, wind_mean_m_s=3.0, wind_gust_m_s=1.0, seed=90210)
    plant, wind, params = sample(sc, run, run + 1)
    w_true = float(params["omega_max_rad_s"][0])
    assert w_true == pytest.approx(288.1, abs=0.2)
    w_hat, _ = _learned(plant, BASE.replace(rotor_ceiling_floor_fraction=0.9), monkeypatch, wind=wind)
    assert w_hat[0] == AF.omega_max_rad_s and np.all(np.diff(w_hat) <= 0.0)
    assert w_hat.min() >= 0.99 * w_true
    assert w_hat[-1] <= 1.025 * w_true


def test_a_nominal_weak_vehicle_learns_only_what_its_attitude_shows(monkeypatch):
    """The model vehicle with rotors topping out at 0.9 w_max and no wind: its attitude follows at the ceiling (s_att
    mostly inside S_DEAD), so w_hat stays near the model's -- the estimate learns where the clip costs torque, from
    above, never below the truth."""
    weak = dataclasses.replace(AF, omega_max_rad_s=0.9 * AF.omega_max_rad_s)
    w_hat, _ = _learned(weak, BASE.replace(rotor_ceiling_floor_fraction=0.85), monkeypatch)
    assert w_hat.min() >= weak.omega_max_rad_s and w_hat[-1] < AF.omega_max_rad_s


def test_a_strong_vehicle_and_the_nominal_one_keep_the_model_ceiling(monkeypatch):
    """Rotors 8 % above the model's: w_hat stays within 2 % of w_max. The nominal [10, 10, 10] step: w_hat within 1 %,
    the settling times within 5 ms of off (18-seed score: 1.298 / 1.298 / 1.297 x either way)."""
    strong = dataclasses.replace(AF, omega_max_rad_s=1.08 * AF.omega_max_rad_s)
    w_hat, _ = _learned(strong, BASE.replace(rotor_ceiling_floor_fraction=0.9), monkeypatch)
    assert w_hat[-1] >= 0.98 * AF.omega_max_rad_s
    w_hat, on = _learned(AF, BASE.replace(rotor_ceiling_floor_fraction=0.9), monkeypatch)
    assert w_hat[-1] >= 0.99 * AF.omega_max_rad_s
    off = simulate_batch(AF, BASE, (10.0, 10.0, 10.0), 4.0, model=AF)
    for ax in "xyz":
        assert on.settling_s[ax][0] == pytest.approx(off.settling_s[ax][0], abs=0.005)
