"""sim-vehicle as a process: CLI errors, clean shutdown, lockstep determinism, real-time rate (real UDP)."""
import signal
import socket
import subprocess
import time

import pytest

from conftest import PYTHON, free_udp_port, start_process, stop_process

from quadlink.link import MavConnection, mavlink as ml
from sim_vehicle.streams import PX4_ONBOARD_HZ

SIM = [PYTHON, "-m", "sim_vehicle"]


def run_cli(args, timeout=30):
    return subprocess.run(SIM + args, capture_output=True, text=True, timeout=timeout,
                          cwd=str(__import__("conftest").REPO))


@pytest.mark.parametrize("args,named", [
    (["--autopilot", "inav"], "inav"), (["--out", "udp://127.0.0.1:1"], "udp://127.0.0.1:1"),
    (["--sysid", "0"], "--sysid"), (["--home", "1,2"], "1,2"), (["--speedup", "-1"], "-1"),
    (["--airframe", "/nonexistent.toml"], "/nonexistent.toml"), (["--signing-key", "abc"], "64 hex"),
    (["--param", "NOPE=1"], "NOPE"), (["--param", "COM_OF_LOSS_T=99"], "out of range"),
    (["--lockstep", "--lockstep-timeout", "nan"], "--lockstep-timeout"),    # was: waited forever
    (["--lockstep", "--lockstep-timeout", "1e308"], "3600"),               # was: waited forever too
])
def test_bad_arguments_one_line_exit_2(args, named):
    r = run_cli(args + ["--out", f"udpin:127.0.0.1:{free_udp_port()}"] if "--out" not in args else args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], r.stderr


def test_port_in_use_one_line_exit_2():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        r = run_cli(["--out", f"udpin:127.0.0.1:{s.getsockname()[1]}"])
    finally:
        s.close()
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "in use" in r.stderr


def test_sigterm_and_sigint_clean_exit():
    for sig in (signal.SIGTERM, signal.SIGINT):
        port = free_udp_port()
        obs = MavConnection(f"udpin:127.0.0.1:{port}")
        p = start_process(SIM + ["--out", f"udpout:127.0.0.1:{port}"], stderr=subprocess.PIPE, text=True)
        try:
            assert obs.wait_message("HEARTBEAT", 20) is not None
            p.send_signal(sig)
            assert p.wait(10) == 0
            err = p.stderr.read()
            assert "loopback only" in err and "stopped:" in err
        finally:
            stop_process(p)
            obs.close()


def fly_lockstep(tmp_path, tag, frames=750):
    """A deterministic offboard controller: one setpoint per new frame (LOCAL_POSITION_NED closes a frame)."""
    port = free_udp_port()
    ctl = MavConnection(f"udpin:127.0.0.1:{port}", 255, 190)
    log = tmp_path / f"{tag}.csv"
    tlog = tmp_path / f"{tag}.tlog"
    p = start_process(SIM + ["--lockstep", "--quiet", "--out", f"udpout:127.0.0.1:{port}", "--log", str(log),
                             "--tlog", str(tlog)])
    seen_t, answered = [], 0
    try:
        deadline = time.monotonic() + 60
        while answered < frames and time.monotonic() < deadline:
            for m in ctl.poll(0.5):
                if m.get_type() != "LOCAL_POSITION_NED" or (seen_t and m.time_boot_ms <= seen_t[-1]):
                    continue
                seen_t.append(m.time_boot_ms)
                if answered == 50:
                    ctl.send(ctl.mav.command_long_encode(1, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
                    ctl.send(ctl.mav.command_long_encode(1, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                                         0, 0))
                # setpoint depends only on the frame: climb to 3 m, then 2 m north
                n = 2.0 if m.time_boot_ms > 1500 else 0.0
                ctl.send(ctl.mav.set_position_target_local_ned_encode(m.time_boot_ms, 1, 1, 1, 0x09F8, n, 0, -3.0,
                                                                      0, 0, 0, 0, 0, 0, 0, 0))
                answered += 1
        final = (m.x, m.z) if answered else None
        # the frame answering our last setpoint: then both runs have handled exactly `frames` setpoints
        assert ctl.wait_message("LOCAL_POSITION_NED", 10, lambda m: m.time_boot_ms == 4 * frames) is not None
    finally:
        stop_process(p)
        ctl.close()
    assert answered == frames, f"only {answered} frames answered"
    return log.read_text() + "\n" + tlog.read_bytes().hex(), seen_t, final


def test_lockstep_two_runs_identical(tmp_path):
    log1, t1, f1 = fly_lockstep(tmp_path, "a")
    log2, t2, f2 = fly_lockstep(tmp_path, "b")
    assert t1 == list(range(0, 4 * len(t1), 4))            # one 4 ms period (250 Hz) per setpoint, no gaps
    assert t1 == t2 and len(log1.splitlines()) > 700
    assert log1 == log2                                   # state log and the whole .tlog, byte for byte
    rows = [r.split(",") for r in log1.splitlines()[1:-1]]
    assert rows[60][1] == "OFFBOARD" and rows[60][2] == "1"
    assert f1[1] < -2.5 and f1[0] > 0.2                     # climbed toward 3 m and started moving north


def test_lockstep_free_runs_when_controller_goes_quiet():
    port = free_udp_port()
    ctl = MavConnection(f"udpin:127.0.0.1:{port}", 255, 190)
    p = start_process(SIM + ["--lockstep", "--quiet", "--lockstep-timeout", "0.5", "--out", f"udpout:127.0.0.1:{port}"])
    try:
        m = ctl.wait_message("LOCAL_POSITION_NED", 20)
        assert m.time_boot_ms == 0
        ctl.send(ctl.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x09F8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        m = ctl.wait_message("LOCAL_POSITION_NED", 5, lambda m: m.time_boot_ms == 4)
        assert m is not None
        assert ctl.wait_message("LOCAL_POSITION_NED", 0.3, lambda m: m.time_boot_ms > 4) is None   # waits
        m = ctl.wait_message("LOCAL_POSITION_NED", 10, lambda m: m.time_boot_ms > 1000)            # free-runs
        assert m is not None
    finally:
        stop_process(p)
        ctl.close()


def test_realtime_run_keeps_its_rate():
    """Real time: the vehicle clock never runs ahead of the wall clock, and telemetry keeps its rate in vehicle time.
    How close to 1.0 the simulated/wall ratio stays is a speed figure (bench/timings.py prints it), not asserted:
    a loaded machine may slow the vehicle down, and that is reported by the vehicle, not a test failure."""
    port = free_udp_port()
    obs = MavConnection(f"udpin:127.0.0.1:{port}")
    p = start_process(SIM + ["--quiet", "--out", f"udpout:127.0.0.1:{port}"])
    try:
        first = obs.wait_message("ATTITUDE", 20)
        w0, t0, n = time.monotonic(), first.time_boot_ms, 0
        last = first
        while time.monotonic() - w0 < 3.0:
            for m in obs.poll(0.1):
                if m.get_type() == "ATTITUDE":
                    last, n = m, n + 1
        wall = time.monotonic() - w0
        sim_s = (last.time_boot_ms - t0) / 1000.0
        assert 0 < sim_s < 1.1 * wall + 0.1, f"vehicle clock ran ahead: {sim_s:.3f} s simulated in {wall:.3f} s wall"
        hz = PX4_ONBOARD_HZ["ATTITUDE"]         # PX4's onboard-link default (sim_vehicle/streams.py): 100 Hz
        assert 0.8 * hz * sim_s <= n <= 1.2 * hz * sim_s + 2, f"{n} ATTITUDE in {sim_s:.2f} s vehicle time ({hz:g} Hz)"
    finally:
        stop_process(p)
        obs.close()


def test_tcp_server_link():
    from conftest import free_tcp_port
    port = free_tcp_port()
    p = start_process(SIM + ["--quiet", "--out", f"tcpin:127.0.0.1:{port}"])
    try:
        c = MavConnection(f"tcp:127.0.0.1:{port}", 255, 190, wait_for_server_s=20)    # the vehicle is starting
        try:
            assert c.wait_message("HEARTBEAT", 10) is not None
            c.send(c.mav.command_long_encode(1, 1, ml.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0))
            assert c.wait_message("AUTOPILOT_VERSION", 10) is not None
        finally:
            c.close()
    finally:
        stop_process(p)
