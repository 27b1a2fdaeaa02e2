"""quadlink's commands on values and paths no issue listed (found by trying, session 6): exit 2 with one line
naming the value, before any work; never a traceback, a hang or a run whose report cannot be written.
In-process (quadlink.cli.main.main), so each case costs milliseconds; a case that passed validation before
the fix runs briefly into its old failure (fly: a 0.2 s heartbeat wait on a free port)."""
from __future__ import annotations

import json

import pytest

from conftest import free_udp_port
from quadlink.cli.main import main


def _run(capsys, *argv):
    argv = [str(a) for a in argv]
    if any("{port}" in a for a in argv):
        argv = [a.format(port=free_udp_port()) for a in argv]
    try:
        code = main(argv)
    except SystemExit as e:                  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err.strip()
    return code, err


def _fly(*extra):
    """quadlink fly on a port nothing sends to (the port is picked when the test runs, not at collection)."""
    return ("fly", "--connect", "udpin:127.0.0.1:{port}", "--heartbeat-timeout", 0.2, "--target", 0, 0, -1, *extra)


@pytest.mark.parametrize("argv, words", [
    # before: OverflowError traceback (exit 1)
    (("simulate", "--duration", "1e308", "--no-plots"), ("--duration", "1e308", "control steps")),
    (("simulate", "--target", "1e308", 0, 0, "--no-plots"), ("--target", "1e308", "10000 m")),
    (("montecarlo", "--duration", "1e308"), ("--duration", "1e308", "<= 3600")),
    (("tune", "--duration", "1e308"), ("--duration", "1e308", "<= 3600")),
    # before: accepted; the run's metrics overflowed into 'Out of range float values are not JSON compliant'
    (("montecarlo", "--target", "1e308", 0, 0), ("--target", "1e308", "10000 m")),
    (("tune", "--target", 0, 0, "1e5"), ("--target", "1e5", "10000 m")),
    # before: 4e305 physics substeps per control step: hung
    (("simulate", "--physics-hz", "1e308", "--no-plots"), ("--physics-hz", "1e308", "at most 1000")),
    # before: sent as a NaN PARAM_SET after the heartbeat
    # before: an OverflowError traceback (1e308); a flight until the SMC's actuator setpoint was inf (20 Hz)
    (("demo", "--rate-hz", "1e308"), ("--rate-hz", "100..1000", "1e+308")),
    pytest.param(("demo", "--rate-hz", "20"), ("--rate-hz", "100..1000", "20"), marks=pytest.mark.process),
    # before: wrote metrics.json and the figures into the current directory
    (("simulate", "--duration", 0.1, "--no-plots", "--out", ""), ("--out ''", "empty")),
    # before: accepted; 120 s of vehicle time without reaching the target, exit 1
    pytest.param(_fly("--rate-hz", "0.001"), ("--rate-hz", "2..1000", "0.001"), marks=pytest.mark.process),
    pytest.param(_fly("--rate-hz", "1e6"), ("--rate-hz", "2..1000"), marks=pytest.mark.process),
    pytest.param(_fly("--param", "MPC_XY_P=nan"), ("--param MPC_XY_P", "'nan'", "finite"), marks=pytest.mark.process),
])
def test_out_of_range_values_are_one_line_naming_them(capsys, argv, words):
    code, err = _run(capsys, *argv)
    assert code == 2 and "\n" not in err and "Traceback" not in err, err
    assert all(w in err for w in words), err


@pytest.mark.parametrize("argv", [
    ("simulate", "--no-plots", "--duration", 0.1, "--out"),
    ("montecarlo", "--runs", 1, "--duration", 2, "--hold", 0, "--executor", "serial", "--out"),
    ("tune", "--runs", 1, "--population", 4, "--generations", 1, "--executor", "serial", "--out"),
    ("demo", "--out"),
    pytest.param(_fly("--out"), marks=pytest.mark.process),
])
def test_unwritable_out_directory_is_refused_before_the_run(capsys, tmp_path, argv):
    # before: a FileNotFoundError/NotADirectoryError traceback (simulate, montecarlo, tune, demo) after or
    # before the run, or (fly) a flight whose report was then lost
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code, err = _run(capsys, *argv, blocker / "out")
    assert code == 2 and "\n" not in err and "Traceback" not in err, err
    assert "--out" in err and "cannot create the directory" in err and str(blocker) in err, err


@pytest.mark.process
@pytest.mark.parametrize("option", ["--log", "--signing-timestamp-file"])
def test_fly_output_file_in_a_missing_directory_is_refused_before_connecting(capsys, tmp_path, option):
    key = ("--signing-key", "ab" * 32) if option == "--signing-timestamp-file" else ()
    code, err = _run(capsys, *_fly(*key, option, tmp_path / "missing" / "f"))   # before: --log traceback
    assert code == 2 and "\n" not in err and option in err and "does not exist" in err, err


def test_montecarlo_with_diverging_runs_writes_null_statistics(capsys, tmp_path):
    # a 30 m/s storm through the largest drag an airframe may have (100 N s/m) diverges every run (NaN states):
    # before, the sweep ran and then exit 2 with "Out of range float values are not JSON compliant: nan" and no
    # summary; now the summary says 0 % converged, NaN -> null. (This test used --drag 1e6, refused since the
    # airframe's physical ranges: see test_params_ranges.py.)
    code, _ = _run(capsys, "montecarlo", "--runs", 2, "--duration", 2, "--hold", 0, "--executor", "serial",
                   "--drag", "100", "--wind", "30,10", "--no-progress", "--out", tmp_path)
    assert code == 0
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["convergence_rate"] == 0.0 and doc["diverged"] == 2 and doc["scenario"]["drag_N_s_m"] == 100


@pytest.mark.unit
@pytest.mark.parametrize("url", ["udpin:127.0.0.1:²", "tcp:127.0.0.1:١٤٥٤٠"])
def test_connection_url_port_must_be_ascii_digits(url):
    # before: '²' passed str.isdigit and int() raised "invalid literal for int() with base 10" (naming no URL);
    # Arabic-Indic digits were silently read as port 14540
    from quadlink.link.endpoint import LinkError, parse_endpoint
    with pytest.raises(LinkError, match="is not an integer in 0..65535") as e:
        parse_endpoint(url)
    assert url in str(e.value)


@pytest.mark.process
def test_sim_vehicle_controller_ids_must_be_ascii_digits(capsys):
    from sim_vehicle.cli import main as sim_main
    code = sim_main(["--out", f"udpout:127.0.0.1:{free_udp_port()}", "--controller", "²:1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--controller must be SYS:COMP" in err and "\n" not in err, err   # before: int() literal
