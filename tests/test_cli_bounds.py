"""Counts and limits no issue listed. Counts on the batch commands (montecarlo --runs / --seed, tune --runs / --population / --generations /
--validate-runs / --seed): bounded by memory and time a real user would not reach, refused in one line naming the
value and the limit, exit 2, before any work. Before (session 6): `montecarlo --runs 1000000000` was accepted (hours
of work, then ~500 GB of results to merge); `--runs 1e9` was refused as "must be an integer >= 1". fly's
--telemetry-hz, --accept-radius, --stale-s (below)."""
from __future__ import annotations

import os

import pytest

from conftest import free_udp_port
from quadlink.cli.main import main
from quadlink.cli.montecarlo import MAX_RUNS, CliError, parse_int


def _run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err.strip()


@pytest.mark.parametrize("argv, words", [
    (("montecarlo", "--runs", "1e9"), ("--runs", "1e9", "10,000,000", "bytes")),
    (("montecarlo", "--runs", "1000000000"), ("--runs", "1000000000", "10,000,000")),
    (("montecarlo", "--runs", "nan"), ("--runs", "nan", "integer")),
    (("montecarlo", "--runs", "2.5"), ("--runs", "2.5", "integer")),
    (("montecarlo", "--runs", ""), ("--runs", "''", "integer")),
    (("montecarlo", "--runs", "-1"), ("--runs", "-1", "1..")),
    (("montecarlo", "--seed", "1e30"), ("--seed", "1e30", "9,223,372,036,854,775,807")),
    (("tune", "--runs", "1e9"), ("--runs", "1e9", "250,000")),
    (("tune", "--population", "1e9"), ("--population", "1e9", "125,000")),
    (("tune", "--generations", "1e12"), ("--generations", "1e12", "100,000")),
    (("tune", "--validate-runs", "1e9"), ("--validate-runs", "1e9", "10,000,000")),
    (("tune", "--seed", "-1"), ("--seed", "-1", "0..")),
    # before: ran, the run lines showing a wind of 2e308 m/s
    (("montecarlo", "--wind", "1e308,0"), ("--wind MEAN", "1e308", "<= 100")),
    (("montecarlo", "--wind", "3,1e308"), ("--wind GUST", "1e308", "<= 50")),
    (("tune", "--wind", "1e308,1"), ("--wind MEAN", "1e308", "<= 100")),
])
def test_batch_counts_are_bounded_in_one_line(capsys, tmp_path, argv, words):
    code, err = _run(capsys, *argv, "--out", tmp_path / "o")
    assert code == 2 and "\n" not in err and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    assert not (tmp_path / "o").exists()             # refused before any work


def test_integral_float_notation_is_a_count():
    assert parse_int("--runs", "1e6", 1, MAX_RUNS) == 1_000_000
    assert parse_int("--runs", " 12 ", 1, MAX_RUNS) == 12
    with pytest.raises(CliError):
        parse_int("--runs", "inf", 1, MAX_RUNS)


@pytest.mark.parametrize("opt, value, words", [
    # before: an internal error in phase configure (OverflowError: float too large to pack with f format), exit 1
    ("--telemetry-hz", "1e-300", ("--telemetry-hz", "1e-300", "2..1000 Hz")),
    ("--telemetry-hz", "0.01", ("--telemetry-hz", "0.01", "2..1000 Hz")),
    ("--telemetry-hz", "1e308", ("--telemetry-hz", "1e+308", "2..1000 Hz")),
    # before: accepted; every target "reached" at once (a 1 m step reported arrived 1.6 s early, where it started)
    ("--accept-radius", "1e308", ("--accept-radius", "1e+308", "--fence-box (50 m)")),
    # before: accepted; the staleness failsafe was off (the controller flies on the last sample for ever)
    ("--stale-s", "1e308", ("--stale-s", "1e+308", "<= 10 s")),
    ("--estimator-latency-ms", "nan", ("--estimator-latency-ms", "nan", "0..200 ms")),
    ("--estimator-latency-ms", "-1", ("--estimator-latency-ms", "-1", "0..200 ms")),
])
def test_fly_limits_are_one_line_before_connecting(capsys, opt, value, words):
    code, err = _run(capsys, "fly", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--heartbeat-timeout", 0.2,
                     "--target", 0, 0, -1, opt, value)
    assert code == 2 and "\n" not in err and "HEARTBEAT" not in err, err
    for w in words:
        assert w in err, (w, err)


def test_fly_path_files_are_bounded(capsys, tmp_path):
    # before: a 300,000-row CSV took 9 s and 180 MB before the first packet (fence checks of every point); there
    # was no limit. MAVLink's mission count is a uint16: at most 65,535 items
    rows = tmp_path / "many.csv"
    rows.write_text("north_m,east_m,down_m\n" + "0.1,0.1,-2\n" * 65_536)
    big = tmp_path / "big.csv"
    big.write_text("north_m,east_m,down_m\n")
    os.truncate(big, 65 * 1024 * 1024)
    for path, words in ((rows, ("65,536 waypoints", "65,535")), (big, ("bytes", "67,108,864"))):
        code, err = _run(capsys, "fly", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--heartbeat-timeout",
                         0.2, "--waypoints", path)
        assert code == 2 and "\n" not in err and "HEARTBEAT" not in err and all(w in err for w in words), err



@pytest.mark.parametrize("argv, words", [
    # before: accepted, flown/simulated to whatever heading float rounding made of 1e308 degrees
    (("simulate", "--yaw-deg", "1e308", "--duration", "1", "--no-plots"), ("--yaw-deg", "1e308", "3600")),
    (("fly", "--yaw", "1e308"), ("--yaw", "1e+308", "3600")),
    (("fly", "--yaw", "-3601"), ("--yaw", "-3601", "3600")),
])
def test_headings_are_within_ten_turns(capsys, tmp_path, argv, words):
    if argv[0] == "fly":
        argv = ("fly", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--heartbeat-timeout", 0.2, "--target", 0, 0,
                -1, *argv[1:])
    code, err = _run(capsys, *argv, "--out", tmp_path / "o")
    assert code == 2 and "\n" not in err and "HEARTBEAT" not in err and all(w in err for w in words), err


def test_a_waypoint_heading_beyond_ten_turns_is_one_line(capsys, tmp_path):
    p = tmp_path / "w.csv"
    p.write_text("north_m,east_m,down_m,yaw_deg\n1,0,-2,90\n2,0,-2,1e308\n")
    code, err = _run(capsys, "fly", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--heartbeat-timeout", 0.2,
                     "--waypoints", p)
    assert code == 2 and "\n" not in err and "yaw_deg" in err and "3600" in err, err
