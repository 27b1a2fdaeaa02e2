"""The wind's push at rest along the x/y braking, learned in flight (Gains.wind_push_window_s; control/windpush.py,
docs/control.md 11.17).

Under linear drag d = p - k v. The disturbance observer (observer.ESO) sees it through its own linear filter H; the
regression of d_hat on the same filter's h = H 1 and H v has zero residual, so it gives k exactly (without the prior
V0; with it k D / (D + V0 n) in closed form), and at rest d_hat -> p. The braking deceleration loses exactly the
tailwind's component along the plan's way to its target (nothing for a headwind or a crosswind), and only the
braking curve: the x/y plan's acceleration in a lagging climb is the one without the push. The row-C vehicles (--vary
mass=0.4,inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 5,2: seed 42 run 472, 5.1 % off; seed 808531 run 941, T/W
1.21) stay under 5 % and converge; off is bit for bit; batch == scalar.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from quadlink.control import reference as ref
from quadlink.control import windpush
from quadlink.control.observer import ESO
from quadlink.core.ops import ARRAY, SCALAR
from quadlink.core.params import Gains, ParamError, load_airframe, load_gains
from quadlink.sim.batch import simulate_batch
from quadlink.studies.montecarlo import Scenario, sample

AF = load_airframe()
BASE = load_gains("robust").replace(wind_push_window_s=0.0, climb_lag_aim_fraction=0.0,
                                    rotor_ceiling_floor_fraction=0.0)   # off (robust.toml has it
# on since session 15); the push alone, without session 16's lagging-climb aim (row C run 472 with it:
# test_climb_aim.py) and session 17's learned rotor ceiling
ON = BASE.replace(wind_push_window_s=5.0)
DT = 1.0 / 250.0
OMEGA = BASE.observer_xy_rad_s


def _ctl(window=5.0, ops=SCALAR):
    ctl = SimpleNamespace(ops=ops, dt=DT, observe=True, shape_xy=SimpleNamespace(rx=0.0, ry=0.0))
    windpush.setup(ctl, SimpleNamespace(wind_push_window_s=window, observer_xy_rad_s=OMEGA))
    return ctl


def _fly(p, k, speed, ticks=2500, ctl=None):
    """A vehicle on a prescribed velocity (speed(t) -> (vx, vy)) under d = p - k v, observed by the controller's ESO
    (the applied acceleration it is told is what makes the velocity so: the observer's own discrete model); yields
    (t, v, d_hat, push) per tick."""
    ctl = _ctl() if ctl is None else ctl
    obs = [ESO(OMEGA, DT, float("inf")), ESO(OMEGA, DT, float("inf"))]
    v = [0.0, 0.0]
    for e in obs:
        e.reset(0.0)
    for i in range(ticks):
        t = i * DT
        d_hat = [e.correct(vi) for e, vi in zip(obs, v)]
        push = windpush.update(ctl, d_hat[0], d_hat[1], v[0], v[1])
        yield t, tuple(v), d_hat, push, ctl
        v_next = speed(t + DT)
        for j in range(2):
            d = p[j] - k * v[j]
            a = (v_next[j] - v[j]) / DT - d               # v_{n+1} = v_n + dt (a + d), as the ESO models it
            obs[j].predict(a)
            v[j] = v_next[j]


def _move(t):
    """0-6 s: a slow excursion (zero at 6 s), then at rest."""
    if t >= 6.0:
        return 0.0, 0.0
    s = math.sin(2.0 * math.pi * t / 6.0)
    return 3.0 * s, -2.0 * s * math.cos(math.pi * t / 6.0)


def test_off_by_default_and_bad_values():
    assert Gains.__dataclass_fields__["wind_push_window_s"].default == 0.0
    assert load_gains("robust").wind_push_window_s == 5.0      # robust.toml (S15_WP) has it on
    for bad in (-1.0, float("nan")):
        with pytest.raises(ParamError, match="wind_push_window_s"):
            BASE.replace(wind_push_window_s=bad)
    ctl = _ctl(0.0)
    assert ctl.wind_push is None and windpush.update(ctl, 1.0, 2.0, 3.0, 4.0) is None
    a = 3.7
    assert windpush.brake(ctl, a, None, 10.0, 0.0) is a


def test_the_regression_gives_the_drag_exactly_and_the_push_at_rest(monkeypatch):
    """Without the prior the residual is zero: k_hat = k at every tick once there is motion; at rest push = p."""
    monkeypatch.setattr(windpush, "V0_M2_S2", 0.0)
    p, k = (1.3, -0.6), 0.31
    for t, v, d_hat, push, ctl in _fly(p, k, _move):
        if t > 0.5:
            assert ctl.wind_k == pytest.approx(k, abs=1e-7)
        if 2.0 < t < 6.0:     # moving: d_hat + k v is the push up to k (v - H v), the ESO's lag 2/omega of v times
            lag = k * (3.0 * 2.0 * math.pi / 6.0) * 2.0 / OMEGA * 1.1      # its largest |v'| (0.40; k v itself: 0.93)
            assert abs(push[0] - p[0]) < lag and abs(push[1] - p[1]) < lag
    assert push[0] == pytest.approx(p[0], abs=1e-6) and push[1] == pytest.approx(p[1], abs=1e-6)
    assert abs(d_hat[0] - p[0]) < 1e-6                     # at rest the estimate itself is the push


def test_the_prior_pulls_the_slope_to_zero_in_closed_form():
    """k_hat = k D / (D + V0 n): D the weighted variance of H v left after the intercepts, n the weighted count."""
    p, k = (0.8, 0.4), 0.25
    for t, v, d_hat, push, ctl in _fly(p, k, _move, ticks=1000):
        pass
    n, shh, _, _, shvx, shvy, svv, _ = ctl.wind_sums
    dvar = svv - (shvx ** 2 + shvy ** 2) / shh
    assert ctl.wind_k == pytest.approx(k * dvar / (dvar + windpush.V0_M2_S2 * n), rel=1e-9)
    assert 0.0 < ctl.wind_k < k


def test_no_wind_and_no_drag_push_nothing():
    for t, v, d_hat, push, ctl in _fly((0.0, 0.0), 0.0, _move, ticks=800):
        assert abs(push[0]) < 1e-12 and abs(push[1]) < 1e-12 and ctl.wind_k < 1e-12   # rounding of the ESO's model
    assert windpush.brake(ctl, 4.2, (0.0, 0.0), 10.0, 5.0) == 4.2


def test_the_braking_loses_the_tailwinds_component_only():
    ctl = _ctl()
    ctl.shape_xy.rx, ctl.shape_xy.ry = 2.0, 1.0                 # the plan 8 m short of (10, 1): u = +x
    assert windpush.brake(ctl, 4.0, (1.5, 0.7), 10.0, 1.0) == pytest.approx(2.5, abs=1e-12)   # tailwind: -1.5
    assert windpush.brake(ctl, 4.0, (-1.5, 0.7), 10.0, 1.0) == 4.0                             # headwind: nothing back
    assert windpush.brake(ctl, 4.0, (0.0, 2.0), 10.0, 1.0) == 4.0                              # crosswind: nothing
    assert windpush.brake(ctl, 4.0, (6.0, 0.0), 10.0, 1.0) == windpush.FLOOR_M_S2              # never below the floor
    assert windpush.brake(ctl, 0.05, (6.0, 0.0), 10.0, 1.0) == 0.05                            # ... nor above a_brake
    assert windpush.brake(ctl, 4.0, (1.5, 0.7), 2.0, 1.0) == 4.0                               # at the target
    ctl.shape_xy.rx, ctl.shape_xy.ry = 0.0, 0.0                 # diagonal: the projection on (3, 4) / 5
    assert windpush.brake(ctl, 4.0, (1.0, 1.0), 3.0, 4.0) == pytest.approx(4.0 - 1.4, abs=1e-12)


def test_batch_equals_scalar_per_vehicle_windows():
    ps, ks, windows = [(1.3, -0.6), (0.2, 0.9), (0.5, 0.5)], [0.31, 0.12, 0.3], [5.0, 2.0, 0.0]
    scal = []
    for p, k, w in zip(ps, ks, windows):
        last = None
        for last in _fly(p, k, _move, ticks=600, ctl=_ctl(w)):
            pass
        scal.append(last)
    ctl = _ctl(np.array(windows), ops=ARRAY)
    obs = [ESO(OMEGA, DT, float("inf"), ARRAY), ESO(OMEGA, DT, float("inf"), ARRAY)]
    v = [np.zeros(3), np.zeros(3)]
    for e in obs:
        e.reset(np.zeros(3))
    kk, pp = np.array(ks), np.array(ps).T
    for i in range(600):
        t = i * DT
        d_hat = [e.correct(vi) for e, vi in zip(obs, v)]
        push = windpush.update(ctl, d_hat[0], d_hat[1], v[0], v[1])
        v_next = _move(t + DT)
        for j in range(2):
            obs[j].predict((v_next[j] - v[j]) / DT - (pp[j] - kk * v[j]))
            v[j] = np.full(3, v_next[j])
    for i, (_, _, _, push_s, ctl_s) in enumerate(scal):
        if windows[i] == 0.0:
            assert push[0][i] == 0.0 and push[1][i] == 0.0
            continue
        assert ctl.wind_k[i] == pytest.approx(ctl_s.wind_k, rel=1e-9, abs=1e-12)
        assert push[0][i] == pytest.approx(push_s[0], rel=1e-9, abs=1e-12)


def _row_c(idx):
    sc = Scenario(airframe=AF, gains=BASE, vary=(("mass", 0.4), ("inertia", 0.3), ("motor_tau", 0.02),
                                                 ("omega_max", 0.1)), wind_mean_m_s=5.0, wind_gust_m_s=2.0, seed=42)
    return sc, sample(sc, idx, idx + 1)


def test_the_row_c_vehicle_braking_into_its_tailwind_no_longer_overshoots():
    """Seed 42 run 472 of row C (0.857 kg, T/W 1.34, wind (4.83, -1.29) m/s): x 5.1 % past its target off (the
    braking curve counted on the tilt the tailwind takes), 3.6 % on, settling no later. (Session 14's 1.4 % took the
    push also from the x/y plan's acceleration in the lagging climb, the z lag priority's floor: not the curve's
    doing, and run 941 of @808531 did not converge with it -- the test below.)"""
    sc, (plant, wind, params) = _row_c(472)
    assert params["mass_kg"][0] == pytest.approx(0.857, abs=1e-3)
    off, on = (simulate_batch(plant, g, (10.0, 10.0, 10.0), 10.0, model=sc.airframe, wind=wind, hold_s=1.0)
               for g in (BASE, ON))
    assert off.overshoot_pct["x"][0] > 5.0
    assert on.overshoot_pct["x"][0] < 4.0 and on.overshoot_pct["y"][0] < 2.0
    assert on.settling_s["x"][0] < off.settling_s["x"][0]
    assert bool(on.converged[0])


def test_the_push_narrows_the_braking_curve_not_the_climbs_acceleration(monkeypatch):
    """Row C @808531 run 941 (0.90 kg, T/W 1.21, wind (4.65, 1.85) m/s, gusts 2 m/s) lags its climb, so the z lag
    priority floors the x/y budget at what the braking curve counts on. The push narrows the curve only: the x/y
    plan is the one without the push, tick for tick, until that narrower curve binds (1.96 s), and the vehicle then
    converges, x / y <= 1 % past (off 0.54 / 1.17 %). With the push also taken from that floor (session 14) the x/y
    plan's acceleration followed the push of the moment from the first ticks, and the vehicle flew x 6.0 % past and
    did not converge."""
    sc = Scenario(airframe=AF, gains=BASE, vary=(("mass", 0.4), ("inertia", 0.3), ("motor_tau", 0.02),
                                                 ("omega_max", 0.1)), wind_mean_m_s=5.0, wind_gust_m_s=2.0, seed=808531)
    plant, wind, params = sample(sc, 941, 942)
    assert params["thrust_to_weight"][0] == pytest.approx(1.214, abs=1e-3)
    step = ref.PlanarShaper.step
    plans = {}
    for name, g in (("off", BASE), ("on", ON)):
        rec = plans[name] = []

        def rec_step(self, tx, ty, a_lim=None, a_brake=None, rec=rec):
            rec.append((float(self.rx[0]), float(self.ry[0]), float(a_lim[0]), float(a_brake[0])))
            return step(self, tx, ty, a_lim, a_brake)
        monkeypatch.setattr(ref.PlanarShaper, "step", rec_step)
        res = simulate_batch(plant, g, (10.0, 10.0, 10.0), 10.0, model=sc.airframe, wind=wind, hold_s=1.0)
        plans[name + "_res"] = res
    off, on = np.array(plans["off"]), np.array(plans["on"])
    early = slice(0, int(1.9 / DT))
    assert np.array_equal(on[early, :3], off[early, :3])                 # the plan and its budget: the same
    assert np.all(on[int(0.5 / DT):int(1.9 / DT), 3] < off[int(0.5 / DT):int(1.9 / DT), 3] - 0.3)   # its curve: not
    res = plans["on_res"]
    assert bool(res.converged[0])
    assert res.overshoot_pct["x"][0] < 1.0 and res.overshoot_pct["y"][0] < 1.0


def test_the_calm_nominal_step():
    """No wind, the model's vehicle (no drag): the estimate sees only the tracking transients (d_hat along the braking
    while the vehicle lags its plan), which the push takes from the braking: x 3.2336 -> 3.2362 s (the 1.3 x limit is
    3.238 s); within 4 ms of off, no more overshoot than 0.02 %."""
    off, on = (simulate_batch(AF, g, (10.0, 10.0, 10.0), 6.0, model=AF) for g in (BASE, ON))
    for ax in "xyz":
        assert on.settling_s[ax][0] == pytest.approx(off.settling_s[ax][0], abs=0.004)
        assert on.overshoot_pct[ax][0] <= off.overshoot_pct[ax][0] + 0.02
