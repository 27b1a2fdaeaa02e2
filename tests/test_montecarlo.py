"""quadlink montecarlo: sampling, physics of the sweep, CLI contract."""
import dataclasses
import json

import numpy as np
import pytest

from quadlink import cli
from quadlink.studies.montecarlo import Scenario, run_chunk, sample
from quadlink.core.params import load_airframe, load_gains

AF, G = load_airframe(), load_gains()


@pytest.mark.parametrize("argv,needle", [
    (["--runs", "abc"], "'abc'"), (["--runs", "0"], "'0'"), (["--vary", "foo=1"], "foo"),
    (["--vary", "mass=2"], "mass=2"), (["--vary", "mass"], "mass"), (["--vary", "mass=x"], "'x'"),
    (["--wind", "3"], "'3'"), (["--wind", "a,1"], "'a'"), (["--executor", "nope"], "nope"),
    (["--seed", "-1"], "'-1'"), (["--duration", "0"], "'0'"), (["--wind", "3,1", "--drag", "0"], "--drag 0"),
    (["--vary", "mass=0.9,omega_max=0.5"], "omega_max_rad_s")])
def test_bad_arguments_give_one_line_naming_the_value(argv, needle, capsys, tmp_path):
    code = cli.main(["montecarlo", "--out", str(tmp_path), "--no-progress"] + argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("quadlink montecarlo: ") and needle in err[0], err


def test_run_i_depends_only_on_seed_and_i():
    sc = Scenario(AF, G, vary=(("mass", 0.3), ("inertia", 0.3), ("omega_max", 0.1), ("motor_tau", 0.02)),
                  wind_mean_m_s=3.0, wind_gust_m_s=1.0, seed=5)
    whole, w_whole, p_whole = sample(sc, 0, 10)
    part, w_part, p_part = sample(sc, 3, 6)
    for k in p_whole:
        np.testing.assert_array_equal(p_part[k], p_whole[k][3:6], err_msg=k)
    np.testing.assert_array_equal(w_part.phase, w_whole.phase[:, :, 3:6])
    other, _, p_other = sample(dataclasses.replace(sc, seed=6), 0, 10)
    assert not np.allclose(p_other["mass_kg"], p_whole["mass_kg"])
    # the variations are the requested ones: mass within +-30 %, motor lag within [0, 0.02] s
    m = p_whole["mass_kg"] / AF.mass_kg
    assert np.all((m >= 0.7) & (m <= 1.3)) and m.std() > 0.05
    assert np.all((p_whole["motor_tau_s"] >= 0) & (p_whole["motor_tau_s"] <= 0.02))
    np.testing.assert_allclose(np.hypot(p_whole["wind_x_m_s"], p_whole["wind_y_m_s"]), 3.0)


def test_gust_has_the_requested_rms():
    sc = Scenario(AF, G, wind_mean_m_s=0.0, wind_gust_m_s=1.5, seed=2)
    _, wind, _ = sample(sc, 0, 400)
    t = np.linspace(0, 60, 601)
    gx = np.stack([wind.at(ti)[0] for ti in t])               # (601, 400)
    gz = np.stack([wind.at(ti)[2] for ti in t])
    # RMS over vehicles and time: sqrt(K * amp^2 / 2) = GUST horizontally, GUST/2 vertically
    assert np.sqrt((gx ** 2).mean()) == pytest.approx(1.5, rel=0.05)
    assert np.sqrt((gz ** 2).mean()) == pytest.approx(0.75, rel=0.05)


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_sweep_convergence_follows_the_predicted_altitude_sag():
    """Paper gains, mass +-30 %, calm air: the nominal controller leaves a steady altitude error
    (|g (m/m0 - 1)| - k7) / (alpha7 k8) (tests/test_batch.py derives it). Runs whose predicted sag is
    clearly outside the 2 % band (0.2 m) never settle in z; runs clearly inside all do."""
    g = G.replace(alpha_z_1_s=3.0, k_switch_z_m_s2=1.0, k_linear_z_1_s=2.0)     # paper alpha7, k7, k8
    sc = Scenario(AF, g, vary=(("mass", 0.3),), duration_s=6.0, seed=3, hold_s=0.5)
    r = run_chunk((sc, 0, 16))
    d = AF.gravity_m_s2 * np.abs(r["mass_kg"] / AF.mass_kg - 1.0)
    sag = np.maximum(d - g.k_switch_z_m_s2, 0.0) / (g.alpha_z_1_s * g.k_linear_z_1_s)
    far, near = sag > 0.25, sag < 0.12
    assert far.sum() >= 3 and near.sum() >= 3
    assert np.all(np.isnan(r["z_settling_time_s"][far])) and not r["converged"][far].any()
    assert np.all(np.isfinite(r["z_settling_time_s"][near]))
    assert r["diverged"].sum() == 0


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_cli_writes_summary_histograms_and_runs(tmp_path, capsys):
    out = tmp_path / "mc"
    code = cli.main(["montecarlo", "--runs", "8", "--vary", "mass=0.3,inertia=0.3", "--wind", "2,0.5",
                     "--duration", "4", "--hold", "0.5", "--seed", "1", "--executor", "serial", "--out", str(out), "--no-progress"])
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    runs = np.load(out / "runs.npz")
    assert s["runs"] == 8 and s["convergence_rate"] == pytest.approx(runs["converged"].mean())
    assert s["converged"] == int(runs["converged"].sum())
    assert set(s["x"]) == {"rise_time_s", "overshoot_pct", "settling_time_s"}
    finite = runs["z_settling_time_s"][np.isfinite(runs["z_settling_time_s"])]
    if finite.size:
        assert s["z"]["settling_time_s"]["max"] == pytest.approx(finite.max())
    worst = s["worst_cases"]["z_settling"][0]
    i = worst["run"]
    assert worst["params"]["mass_kg"] == pytest.approx(float(runs["mass_kg"][i]))
    zs = runs["z_settling_time_s"]
    assert (worst["metrics"]["z"]["settling_time_s"] is None) == bool(np.isnan(zs).any())
    assert s["bang_bang_nominal"]["z"]["settling_time_s"] > 0
    assert s["scenario"]["drag_N_s_m"] == pytest.approx(0.15)          # wind with a drag-free airframe
    assert (out / "histograms.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "converged" in text and "vehicle-steps" in text


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_pid_summary_states_the_pid_gains_and_its_bound(tmp_path, capsys):
    """--controller pid: the summary holds the gains the PID flew (PX4's defaults), not the SMC's --gains, and the
    bang-bang column is the bound under the PID's own tilt limit."""
    from quadlink.analysis import bangbang
    from quadlink.control.pid import PIDGains
    out = tmp_path / "mc"
    code = cli.main(["montecarlo", "--controller", "pid", "--runs", "2", "--duration", "3", "--executor", "serial",
                     "--out", str(out), "--no-progress"])
    assert code == 0
    s = json.loads((out / "summary.json").read_text())["scenario"]
    assert s["gains"] == dataclasses.asdict(PIDGains()) and s["gains_type"] == "PIDGains"
    assert s["law"] is None and s["gains_file"] is None
    bound = json.loads((out / "summary.json").read_text())["bang_bang_nominal"]
    assert bound["x"]["settling_time_s"] == pytest.approx(
        bangbang.bounds(AF, PIDGains().tilt_max_deg, (10.0, 10.0, 10.0))["x"]["settling_time_s"])
    assert "PIDGains defaults" in capsys.readouterr().err
