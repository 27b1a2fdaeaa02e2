"""The Python API (quadlink/api.py) and examples/*.py, each example run as a process against lockstep
sim-vehicles on free ports over real UDP (the examples take the connection URLs as arguments); and the API's
contract: leaving the `with` block by an exception lands and disarms, a move outside the fence is refused
before it starts, a dead link is a FlightError with the CLI's exit code."""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from conftest import PYTHON, free_udp_port
from flyhelpers import vehicle_argv

pytestmark = pytest.mark.process

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
FAST = ("--param", "MPC_LAND_SPEED=3", "--param", "COM_DISARM_LAND=0.5")


def _run_example(proc, name, n_vehicles=1, timeout_s=180):
    ports = [free_udp_port() for _ in range(n_vehicles)]
    ex = proc([PYTHON, str(EXAMPLES / name), *[f"udpin:127.0.0.1:{p}" for p in ports]],
              stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    for n, p in enumerate(ports):
        proc(vehicle_argv("px4", [p], extra=FAST + ("--instance", str(n))), stdout=subprocess.DEVNULL,
             stderr=subprocess.DEVNULL)
    out = ex.communicate(timeout=timeout_s)[0].decode()
    assert ex.returncode == 0, out
    return out


def test_takeoff_goto_land(proc):
    out = _run_example(proc, "takeoff_goto_land.py")
    assert "reached [3.0, -2.0, -4.0]" in out and "landed: True, armed False" in out, out


def test_waypoint_square(proc):
    out = _run_example(proc, "waypoint_square.py")
    assert out.count("corner ") == 4, out
    assert "heading 90 deg" in out, out          # the second side flown facing east (NED yaw 90)


def test_circle(proc):
    out = _run_example(proc, "circle.py")
    rms = float(out.split("tracking RMS ")[1].split(" m")[0])
    assert 0 < rms < 0.05, out                    # 2 m circle at 1.57 m/s (measured 0.006 m; docs/api.md)


def test_three_vehicles(proc):
    out = _run_example(proc, "three_vehicles.py", n_vehicles=3, timeout_s=240)
    for i in range(3):
        assert f"vehicle {i}: reached" in out, out


def _vehicle(proc):
    port = free_udp_port()
    proc(vehicle_argv("px4", [port], extra=FAST), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return f"udpin:127.0.0.1:{port}"


def test_an_exception_in_the_block_lands_and_disarms(proc):
    import quadlink
    url = _vehicle(proc)
    v = None
    with pytest.raises(RuntimeError, match="the script failed"):
        with quadlink.connect(url) as v:
            v.takeoff(1.5)
            assert v.armed and not v.landed and v.position_ned_m[2] < -1.3
            raise RuntimeError("the script failed")
    assert v is not None and v.landed and not v.armed
    res = v.close()
    phases = [to for _, _, to, _, _ in res.transitions]
    assert phases[-3:] == ["land", "wait_landed", "disarm"], phases


def test_fence_refuses_a_move_before_it_starts(proc):
    import quadlink
    url = _vehicle(proc)
    with quadlink.connect(url, ceiling_m=5.0) as v:
        with pytest.raises(quadlink.FenceError, match="ceiling"):
            v.goto(0, 0, -10)
        assert not v.armed                         # refused before arming: nothing was started
        v.takeoff(1.0)
        with pytest.raises(quadlink.FenceError):
            v.goto(0, 0, -6)
        v.land()
        assert v.landed and not v.armed


def test_no_vehicle_is_a_flight_error_with_the_cli_exit_code():
    import quadlink
    from quadlink.sim.monitor import EXIT_ABORTED
    with pytest.raises(quadlink.FlightError) as ei:
        quadlink.connect(f"udpin:127.0.0.1:{free_udp_port()}", heartbeat_timeout_s=0.5)
    assert ei.value.code == EXIT_ABORTED and "14540" in str(ei.value)


@pytest.mark.realtime
def test_a_bug_in_the_control_tick_aborts_and_lands(proc):
    """A fault inside quadlink (here the controller raising in the middle of a move) is an abort like any other:
    FlightError naming the phase and the exception, and a land request at once, instead of the exception escaping
    while the autopilot flies the last setpoint until its offboard timeout. Real-time vehicle; a second link
    watches it land and disarm."""
    import time

    import quadlink
    from quadlink.link import MavConnection, mavlink
    port, watch = free_udp_port(), free_udp_port()
    proc(vehicle_argv("px4", [port, watch], lockstep=False, extra=FAST), stdout=subprocess.DEVNULL,
         stderr=subprocess.DEVNULL)
    mon = MavConnection(f"udpin:127.0.0.1:{watch}", 250, 191)
    try:
        v = quadlink.connect(f"udpin:127.0.0.1:{port}")
        v.takeoff(1.5)
        assert v.armed and not v.landed

        def broken(*_a, **_k):
            raise ZeroDivisionError("float division by zero")
        v._f.ctl.update_position = broken          # what the loop calls for the SMC (the protocol: update)
        with pytest.raises(quadlink.FlightError, match=r"internal error in phase \w+: ZeroDivisionError"):
            v.goto(2.0, 0.0, -1.5)
        res = v.close()
        assert res.code == 1 and "abort" in [to for _, _, to, _, _ in res.transitions]
        # the vehicle lands and disarms (1.5 m at MPC_LAND_SPEED 3 m/s, COM_DISARM_LAND 0.5 s), judged on its link
        armed, t_end = True, time.monotonic() + 30.0
        while armed and time.monotonic() < t_end:
            for m in mon.poll(0.2):
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert not armed, "the vehicle did not land and disarm after the abort"
    finally:
        mon.close()
