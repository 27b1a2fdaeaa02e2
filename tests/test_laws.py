"""The robust sliding laws and the disturbance observer (quadlink/control/laws.py, observer.py): each law's
closed-form / Lyapunov property on the double integrator it is designed for, batch == scalar for every law
with per-vehicle gains, a mutated law failing, and the --law / --gains NAME command line."""
import math

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink import cli
from quadlink.control import laws, smc
from quadlink.control.observer import ESO, ThrustScaleObserver, observer_gains
from quadlink.core.ops import SCALAR
from quadlink.core.params import LAW_CHOICES, ParamError, load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch

AF = load_airframe()
G = load_gains()
DT = 0.004


def _double_integrator(law, d, t_end, dt=DT, alpha=3.0, k_sw=1.0, k_lin=2.0, y0=1.0):
    """y'' = v + d, reference 0 (e = -y), the law at rate 1/dt, exact ZOH integration; returns (t, e, S)."""
    y, v = y0, 0.0
    n = int(round(t_end / dt))
    es, ss = np.empty(n), np.empty(n)
    for k in range(n):
        e = -y
        s = smc.surface(e, v, 0.0, alpha)
        a, big_s, _ = law.accel(e, s, 0.0, alpha, k_sw, k_lin)
        es[k], ss[k] = e, big_s
        acc = a + d
        y, v = y + v * dt + 0.5 * acc * dt * dt, v + acc * dt
    return np.arange(n) * dt, es, ss


def _law(kind, function="sat", phi=0.05, dt=DT, **kw):
    return laws.SlidingLaw(kind, smc.switch_function(function, phi), phi, dt, SCALAR, **kw)


def test_law_names_agree_with_the_gains_field_choices():
    assert laws.LAW_NAMES == LAW_CHOICES
    assert laws.uses_observer("st-eso") and not laws.uses_observer("paper")
    with pytest.raises(ValueError, match="law must be one of"):
        laws.check_law("pid")


def test_integral_surface_removes_a_constant_matched_disturbance_exactly():
    """Paper law: s* = d / (k_sw/Phi + k_lin) (sat, inside the layer) and e* = -s*/alpha != 0. Conditional
    integrator: at rest sigma' = s = 0, so e -> 0 exactly (here < 1e-7 m after 20 s) with |k_i sigma| <= Phi."""
    d, alpha, k_sw, k_lin, phi = 0.06, 3.0, 1.0, 2.0, 0.05
    s_star = d / (k_sw / phi + k_lin)
    assert s_star < phi                                      # the layer holds it: |d| < k_sw + k_lin Phi
    _, e_p, s_p = _double_integrator(_law("paper"), d, 20.0)
    assert s_p[-1] == pytest.approx(s_star, rel=1e-6)
    assert e_p[-1] == pytest.approx(-s_star / alpha, rel=1e-6)
    law = _law("integral", k_i=2.0)
    _, e_i, s_i = _double_integrator(law, d, 20.0)
    assert abs(e_i[-1]) < 1e-7
    assert s_i[-1] == pytest.approx(s_star, rel=1e-4)        # the integral holds S*, not the error
    assert abs(2.0 * law.sigma) <= phi + 1e-12


def test_conditional_integrator_cannot_wind_up():
    """Far outside the layer (a disturbance no law can hold) |k_i sigma| stays <= Phi: no windup."""
    law = _law("integral", k_i=5.0)
    _, e, s = _double_integrator(law, 30.0, 5.0)
    assert abs(s[-1]) > 1.0
    assert abs(5.0 * law.sigma) <= 0.05 + 1e-12


def test_super_twisting_converges_in_finite_time_on_a_constant_disturbance():
    """With sw = sign and k_tw > |d'| = 0, super-twisting reaches s = 0 in finite time: the residual after
    convergence is set by the sampling (shrinks ~dt^2 when dt halves), and w -> -d. The linear reaching law
    converges only exponentially: its residual at the same time does not depend on dt."""
    d = 0.8
    res, lin = [], []
    for dt in (0.002, 0.001):
        law = _law("st", function="sign", phi=1.0, dt=dt, k_tw=4.0, d_max=10.0)
        _, _, s = _double_integrator(law, d, 6.0, dt=dt, k_sw=3.0, k_lin=0.0, alpha=2.0)
        res.append(np.abs(s[-500:]).max())
        assert law.w == pytest.approx(-d, abs=0.05)
        lin_law = _law("paper", function="sat", phi=1e9, dt=dt)       # pure linear: s' = -k_lin s + d
        _, _, s_l = _double_integrator(lin_law, 0.0, 6.0, dt=dt, k_lin=0.8, alpha=2.0)
        lin.append(abs(s_l[-1]))
    assert res[1] < res[0] / 3.0, res
    assert res[1] < 1e-5
    assert lin[1] == pytest.approx(lin[0], rel=0.02) and lin[1] > 1e-3


def test_eso_estimate_converges_to_a_constant_disturbance_at_the_predicted_rate():
    """Driven by an exact discrete double integrator, the error after k corrections is the closed form
    d - d_hat_k = d0 p^(k-1) (p + k (1 - p)), p = exp(-omega dt) (~ d0 (1 + omega t) exp(-omega t))."""
    omega, d0 = 12.0, 1.7
    eso = ESO(omega, DT, d_max=10.0)
    eso.reset(0.0)
    p = math.exp(-omega * DT)
    v = 0.0
    errs = []
    for k in range(1, 400):
        a = 0.5 * math.sin(0.01 * k)                 # any known input: it must not enter the error
        d_hat = eso.correct(v)
        eso.predict(a)
        v += DT * (a + d0)
        errs.append((k, d0 - d_hat))
    for k, err in errs[::37]:
        assert err == pytest.approx(d0 * p ** (k - 1) * (p + k * (1.0 - p)), rel=1e-9, abs=1e-12)
    assert abs(errs[-1][1]) < 1e-6
    assert observer_gains(0.0, DT) == (0.0, 0.0)       # omega = 0: off


def test_thrust_scale_observer_finds_a_wrong_thrust_gain():
    """v_z' = kappa F - g with kappa = 0.8 (a hover throttle 25 % low): kappa_hat -> 0.8, double pole at F = g."""
    obs = ThrustScaleObserver(10.0, DT, 9.81)
    obs.reset(0.0)
    v = 0.0
    for _ in range(1000):
        k_hat = obs.correct(v)
        f = 9.81 / max(k_hat, 0.5)                    # hover with what the estimate says
        obs.predict(f)
        v += DT * (0.8 * f - 9.81)
    assert obs.kappa == pytest.approx(0.8, abs=1e-6)


@pytest.mark.parametrize("law", laws.LAW_NAMES)
def test_batch_equals_scalar_for_every_law_with_per_vehicle_gains(law):
    """Two vehicles, two gain sets (different observer bandwidths, integral/twisting gains, reserves) in one
    batch reproduce each scalar quadlink.sim.closedloop.simulate log (the tolerance of tests/test_batch.py)."""
    afs = [AF, AF.__class__(**{**AF.__dict__, "mass_kg": 0.75, "motor_tau_s": 0.01})]
    gs = [G.replace(law=law, function="sat", thrust_ceiling_fraction=0.85),
          G.replace(law=law, function="sat", k_integral_z_1_s=3.0, k_twist_xy_m_s3=8.0, observer_z_rad_s=6.0,
                    thrust_ceiling_fraction=0.8, reserve_z_m_s2=1.0, z_lag_priority_1_s=2.0,
                    xy_brake_after_z_fraction=0.5,
                    observer_xy_rad_s=9.0, observer_att_rad_s=20.0, k_switch_z_m_s2=2.0)]
    target = (6.0, -4.0, 5.0)
    # the tolerance of tests/test_batch.py. Both gain sets keep a thrust ceiling: a vehicle whose rotors sit at
    # w_max under an observer law is a locally sensitive loop (an ulp grows x10 every ~4 ticks, measured), so
    # there the float and numpy paths part at ~1e-4 -- a property of the saturated loop, not of the paths
    res = assert_batch_equals_scalar(afs, gs, target, 3.0, tol=1e-6, what=f"{law} ")
    assert np.abs(res.log[:, 1:13, 1] - res.log[:, 1:13, 0]).max() > 1e-3


def test_paper_law_is_unchanged_by_the_law_seam():
    """law = paper (the default) keeps the Table I reproduction bit for bit: the law object runs the same
    operations as smc.accel_command."""
    law = _law("paper", function="sign")
    for e, s in ((0.3, -0.2), (-1.0, 0.5), (0.0, 0.0)):
        sw = smc.switch(s, "sign", 0.05)
        assert law.accel(e, s, 0.7, 3.0, 1.0, 2.0) == (smc.accel_command(e, s, 0.7, 3.0, 1.0, 2.0, sw), s, sw)


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_robust_law_rejects_heavier_vehicle_wind_and_thrust_error_where_paper_sags():
    """A vehicle 25 % heavier, 20 % less thrust gain, in 3 m/s wind: the paper law's z sags outside the band
    (k7 = 1 m/s^2 < the disturbance); the bundled robust gains hold it (converge, small overshoot)."""
    plant = Stacked.broadcast(AF, 1, mass_kg=0.8125, thrust_coeff_N_s2=AF.thrust_coeff_N_s2 * 0.8,
                              linear_drag_N_s_m=0.15)
    from quadlink.sim.batch import Wind
    wind = Wind(np.array([[2.0], [2.2], [0.0]]))
    paper = simulate_batch(plant, G, duration_s=10.0, model=AF, wind=wind, hold_s=1.0)
    robust = simulate_batch(plant, load_gains("robust"), duration_s=10.0, model=AF, wind=wind, hold_s=1.0)
    assert not paper.converged[0]
    assert robust.converged[0]
    assert max(robust.overshoot_pct[a][0] for a in "xyz") < 5.0


def test_a_mutated_integral_law_fails_the_closed_form():
    """An integral law whose integrator never integrates (sigma frozen: a plausible slip) keeps the paper law's
    steady-state error, so test_integral_surface_removes_a_constant_matched_disturbance_exactly would fail."""
    class Frozen(laws.SlidingLaw):
        def _integral(self, e, s, ref_accel, alpha, k_sw, k_lin):
            sigma = self.sigma
            out = super()._integral(e, s, ref_accel, alpha, k_sw, k_lin)
            self.sigma = sigma
            return out
    law = Frozen("integral", smc.switch_function("sat", 0.05), 0.05, DT, SCALAR, k_i=2.0)
    _, e, _ = _double_integrator(law, 0.06, 20.0)
    assert abs(e[-1]) > 1e-4          # the real law: < 1e-7


def test_cli_law_and_bundled_gains_by_name(tmp_path, capsys):
    out = tmp_path / "s"
    assert cli.main(["simulate", "--duration", "3", "--law", "st-eso", "--gains", "tuned", "--no-plots",
                     "--out", str(out)]) == 0
    import json
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["config"]["law"] == "st-eso" and doc["config"]["gains_file"] == "tuned"
    capsys.readouterr()
    assert cli.main(["simulate", "--law", "nope", "--no-plots", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--law" in err and "'nope'" in err
    assert cli.main(["montecarlo", "--runs", "2", "--law", "bogus", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "bogus" in err
    assert cli.main(["simulate", "--gains", "no-such-set", "--no-plots", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no-such-set" in err and "paper, tuned, robust" in err
    with pytest.raises(ParamError):
        load_gains("missing.toml")
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--help"])
    assert "st-eso" in capsys.readouterr().out


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_montecarlo_defaults_to_the_robust_gains_and_thrust_gain_varies(tmp_path, capsys):
    out = tmp_path / "mc"
    assert cli.main(["montecarlo", "--runs", "3", "--duration", "3", "--hold", "0.5", "--vary", "thrust_gain=0.2",
                     "--executor", "serial", "--no-progress", "--out", str(out)]) == 0
    import json
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"]["law"] == load_gains("robust").law
    b = s["params"]["thrust_coeff_N_s2"]
    assert b["min"] < AF.thrust_coeff_N_s2 * 0.97 or b["max"] > AF.thrust_coeff_N_s2 * 1.03
    assert "s8_z" in s["chattering"]["sign_flips_per_s"]
