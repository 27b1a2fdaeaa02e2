"""`quadlink fly` against the bundled vehicle: two real processes over loopback UDP, lockstep.

Each output (attitude, rates, actuator) x each personality (px4, ardupilot) flies the paper's [10, 10, 10]
step, reaches it within 0.1 m and lands; the vehicle's own state log is the witness (not the controller's
opinion). In actuator mode the flown Table I metrics match offline `simulate` within 2 %.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from flyhelpers import Flight, offline_metrics
from quadlink.offboard.flight import LOG_COLUMNS

COMBOS = [(ap, out) for ap in ("px4", "ardupilot") for out in ("attitude", "rates", "actuator")]
TARGET = (10.0, 10.0, 10.0)


def _extra(ap, out):
    return ("--param", "GUID_OPTIONS=8") if ap == "ardupilot" and out != "actuator" else ()


@pytest.fixture(scope="module")
def offline():
    return offline_metrics(20.0)


@pytest.mark.parametrize("autopilot,output", COMBOS)
def test_flies_step_and_lands(tmp_path, autopilot, output, offline):
    # actuator: record the same 20 s as `simulate` for the Table I comparison; others: reach + 2 s hold
    # (the actuator flight is compared with `simulate`'s paper gains: the demo's Table I; fly's default is robust)
    fly_extra = (("--min-step-s", "20", "--gains", "paper") if output == "actuator" else ()) + _extra(autopilot, output)
    tlog = tmp_path / "flight.tlog"
    if (autopilot, output) == ("px4", "actuator"):
        fly_extra += ("--log", str(tlog))
    with Flight(tmp_path, autopilot, output, fly_extra=fly_extra) as f:
        rc = f.wait()
        err = f.err.text()
        assert rc == 0, f"exit {rc}\n{err}"
    assert "flight complete" in f.out.text()
    # transitions in order, one log line each
    order = ["wait_heartbeat -> detect", "-> configure", "-> wait_telemetry", "-> preflight", "-> stream",
             "stream -> arm", "arm -> offboard", "offboard -> step", "step -> hold", "hold -> land",
             "land -> wait_landed", "-> done"]
    pos = [err.find(s) for s in order]
    assert all(p >= 0 for p in pos) and pos == sorted(pos), err
    if output != "actuator":
        # the inner-loop parameters are read at once: names this personality does not have (SMC_ALPHA_ROLL on
        # PX4 and ArduPilot) are known missing after three request/probe rounds (a few round trips: ms here), not
        # after _read_many's 1.5 s timeout (the old code: 1.52 s); the margin is for a loaded machine
        t = {s: next(t for t, line in f.err.lines if s in line) for s in ("-> configure", "-> wait_telemetry")}
        assert t["-> wait_telemetry"] - t["-> configure"] < 1.4, err
    # the vehicle's own log: reached the target within 0.1 m, and ended landed and disarmed
    rows = f.vehicle_rows()
    xs = np.array([[float(r[3 + 8]), float(r[3 + 10]), float(r[3 + 6])] for r in rows])   # paper x, y, z
    err_m = np.linalg.norm(xs - np.array(TARGET), axis=1)
    assert err_m.min() <= 0.1, f"closest approach {err_m.min():.3f} m"
    assert float(rows[-1][3 + 6]) < 0.05 and rows[-1][2] == "0", rows[-1]
    modes = {r[1] for r in rows}
    assert "LAND" in modes and ({"OFFBOARD"} if autopilot == "px4" else {"GUIDED"}) <= modes
    # report: the simulate schema, paper frame, from the flown telemetry
    m = f.metrics()
    for ax in "xyz":
        assert set(m[ax]) >= {"rise_time_s", "overshoot_pct", "settling_time_s"}
        assert m[ax]["settling_time_s"] is not None and m[ax]["settling_time_s"] < m["duration_s"]
        assert abs(m["final_offset"][ax] - 10.0) <= 0.1
    assert m["output"] == output and m["autopilot"] == autopilot
    assert (f.out_dir / "internals.npz").exists() and (f.out_dir / "internals.csv").exists()
    if output == "actuator":
        _assert_matches_offline(m, offline)
    if (autopilot, output) == MATRIX_CASE:
        _assert_passes_the_matrix_judge(m, autopilot, output)
    if tlog.exists():
        _assert_tlog_readable(tlog)


# This flight (paper (10, 10, 10) = NED (10, -10, -10) from the start, hold 2 s, lockstep) is also the flight matrix's
# (px4, rates, 10,-10,-10) case: flown once, judged here both ways (it was flown twice, here and in
# test_fly_matrix, ~2.8 s of CPU each).
MATRIX_CASE = ("px4", "rates")


def _assert_passes_the_matrix_judge(m, autopilot, output):
    """The issue-14 criteria (testkit/flightmatrix.judge: overshoot <= 5 %, settling <= 1.6 x offline per moving
    axis), the control clock and inner-loop model of test_fly_matrix's lockstep steps, and smooth switching."""
    from testkit import flightmatrix as fm
    o = fm.judge(fm.Outcome(fm.Case(autopilot, output, "10,-10,-10"), 0, metrics=m))
    assert o.ok, o.failures
    assert m["link"]["control_clock"] == "frames"
    assert m["link"]["inner_response"]["kind"] == autopilot
    assert m["max_flips_per_s"] < 25.0


def _assert_matches_offline(flown, offline):
    """Same model, same controller: within 2 % of offline simulate. Overshoot is ~0.003 % of the step here
    (a fraction of a millimetre), so it is compared on the 2 %-of-value scale with a 0.05 percentage-point
    (5 mm) floor; the times are compared at 2 % of their value."""
    for ax in "xyz":
        for key in ("rise_time_s", "settling_time_s", "overshoot_pct"):
            a, b = offline[ax][key], flown[ax][key]
            assert a is not None and b is not None, (ax, key, a, b)
            tol = 0.02 * abs(a) + (0.05 if key == "overshoot_pct" else 0.0)
            assert abs(b - a) <= tol, f"{ax} {key}: flown {b:.4f} vs simulate {a:.4f} (tol {tol:.4f})"


def _assert_tlog_readable(tlog):
    """--log writes both directions in the .tlog format pymavlink's mavlogdump/MAVExplorer read."""
    from pymavlink import mavutil
    mlog = mavutil.mavlink_connection(str(tlog))
    seen: dict = {}
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
    assert seen.get("SET_ACTUATOR_CONTROL_TARGET", 0) > 1000          # sent
    assert seen.get("ATTITUDE", 0) > 1000 and seen.get("LOCAL_POSITION_NED", 0) > 1000    # received
    assert seen.get("COMMAND_LONG", 0) >= 3 and seen.get("COMMAND_ACK", 0) >= 3


def test_ardupilot_climb_rate_thrust_is_refused(tmp_path):
    """GUID_OPTIONS bit 3 clear: SET_ATTITUDE_TARGET.thrust would be a climb rate -> refuse, name the parameter."""
    with Flight(tmp_path, "ardupilot", "attitude") as f:
        rc = f.wait()
    assert rc == 2
    assert "GUID_OPTIONS" in f.err.text() and "8" in f.err.text()
    assert "-> arm" not in f.err.text() and "-> stream" not in f.err.text()     # refused before arming


def test_target_above_ceiling_is_refused_before_arming(tmp_path):
    with Flight(tmp_path, "px4", "attitude", fly_extra=("--ceiling", "5")) as f:
        rc = f.wait()
    assert rc == 2 and "ceiling" in f.err.text(), f.err.text()
    assert "-> arm" not in f.err.text()


def test_ned_frame_target(tmp_path):
    """--frame ned: NED (2, 0, -3) is paper (2, 0, 3)."""
    with Flight(tmp_path, "px4", "attitude", fly_extra=("--frame", "ned", "--target", "2", "0", "-3",
                                                        "--hold", "0.5")) as f:
        assert f.wait() == 0, f.err.text()
    rows = f.vehicle_rows()
    xs = np.array([[float(r[3 + 8]), float(r[3 + 10]), float(r[3 + 6])] for r in rows])
    assert np.linalg.norm(xs - np.array([2.0, 0.0, 3.0]), axis=1).min() <= 0.1
    assert math.isclose(f.metrics()["target"][2], 3.0)


# tcp: a TCP client to the vehicle's tcpin server (ArduPilot SITL's tcp:5760 arrangement). The lockstep vehicle
# waits on every socket of the link (MavConnection.wait_sockets: listening socket + accepted clients).
@pytest.mark.parametrize("link", ["udpout", "tcp"])
def test_other_link_kinds(tmp_path, link):
    """quadlink sends first (its 1 Hz HEARTBEAT), so it also works where the vehicle listens: udpout to a
    vehicle's udpin port, or tcp to its tcpin server."""
    with Flight(tmp_path, "px4", "rates", link=link, fly_extra=("--target", "1", "-1", "2", "--hold", "0.5")) as f:
        assert f.wait() == 0, f.err.text()
    rows = f.vehicle_rows()
    xs = np.array([[float(r[3 + 8]), float(r[3 + 10]), float(r[3 + 6])] for r in rows])
    assert np.linalg.norm(xs - np.array([1.0, -1.0, 2.0]), axis=1).min() <= 0.1
    assert rows[-1][2] == "0"


@pytest.mark.realtime
def test_free_running_vehicle_at_speedup(tmp_path):
    """Not lockstep: the vehicle runs on its own clock at 4x wall speed. All phase timing uses the vehicle's
    time_boot_ms, so the 1 s hold is 1 s of vehicle time and the flight is the same as in lockstep."""
    with Flight(tmp_path, "ardupilot", "attitude", lockstep=False, vehicle_extra=("--speedup", "4"),
                fly_extra=("--param", "GUID_OPTIONS=8", "--target", "2", "2", "3", "--hold", "1")) as f:
        assert f.wait() == 0, f.err.text()
    rows = f.vehicle_rows()
    xs = np.array([[float(r[3 + 8]), float(r[3 + 10]), float(r[3 + 6])] for r in rows])
    assert np.linalg.norm(xs - np.array([2.0, 2.0, 3.0]), axis=1).min() <= 0.1, f.err.text()
    assert rows[-1][2] == "0" and float(rows[-1][3 + 6]) < 0.05
    a = re.search(r"t=\s*([0-9.]+)s step -> hold", f.err.text())
    b = re.search(r"t=\s*([0-9.]+)s hold -> land", f.err.text())
    # (a wall-clock hold would be 4 s of vehicle time here; 0.1 s allows for telemetry batching under load)
    assert a and b and abs(float(b.group(1)) - float(a.group(1)) - 1.0) <= 0.1, f.err.text()


def test_ardupilot_guided_nogps(tmp_path):
    """--nogps: ArduPilot's GUIDED_NOGPS (20), which accepts only SET_ATTITUDE_TARGET (reference §2)."""
    with Flight(tmp_path, "ardupilot", "attitude",
                fly_extra=("--nogps", "--param", "GUID_OPTIONS=8", "--target", "1", "1", "2", "--hold", "0.5")) as f:
        assert f.wait() == 0, f.err.text()
    assert "request GUIDED_NOGPS" in f.err.text()
    rows = f.vehicle_rows()
    assert "GUIDED_NOGPS" in {r[1] for r in rows}
    xs = np.array([[float(r[3 + 8]), float(r[3 + 10]), float(r[3 + 6])] for r in rows])
    assert np.linalg.norm(xs - np.array([1.0, 1.0, 2.0]), axis=1).min() <= 0.1
    assert rows[-1][2] == "0"


@pytest.mark.parametrize("output", ["attitude", "rates"])
def test_yaw_target_crosses_the_frame_boundary(tmp_path, output):
    """--frame ned --yaw 30 (30 deg clockwise from North, NED) is the paper's psi = -30 deg (CCW positive):
    the heading goes through quadlink.core.frames on the way out and through the vehicle's frames on the way in."""
    with Flight(tmp_path, "px4", output, fly_extra=("--frame", "ned", "--target", "0", "0", "-2", "--yaw", "30",
                                                    "--hold", "3")) as f:
        assert f.wait() == 0, f.err.text()
    rows = f.vehicle_rows()
    hold = [r for r in rows if r[1] == "OFFBOARD"]
    psi = float(hold[-1][3 + 4])
    assert abs(psi - math.radians(-30.0)) <= math.radians(1.0), math.degrees(psi)


def test_lockstep_flights_are_deterministic(tmp_path):
    """Against the lockstep vehicle the whole flight is a function of the frames: commands are answered before
    the next frame (quadlink holds its setpoint until the ACK), so two runs give identical vehicle state logs
    and identical controller internals, bit for bit."""
    logs = []
    for run in ("a", "b"):
        with Flight(tmp_path / run, "px4", "attitude", fly_extra=("--target", "1", "1", "2", "--hold", "0.5")) as f:
            assert f.wait() == 0, f.err.text()
        internals = np.load(f.out_dir / "internals.npz")["log"]
        # the vehicle's rows while quadlink flew it (after it exits, the vehicle free-runs on the wall clock)
        t_end_us = round(internals[-1, 0] * 1e6)
        rows = [line for line in f.vehicle_csv.read_text().splitlines()[1:] if int(line.split(",", 1)[0]) <= t_end_us]
        logs.append((rows, internals))
    (va, ia), (vb, ib) = logs
    assert len(va) > 1000 and va == vb
    cols = [i for i, c in enumerate(LOG_COLUMNS) if c != "latency_us"]      # wall-clock latency differs
    assert ia.shape == ib.shape and np.array_equal(ia[:, cols], ib[:, cols])
