"""Faults mid-flight, with real processes and real signals:

- kill -9 the vehicle  -> `quadlink fly` notices the stale telemetry (limit 0.5 s), exits non-zero with the reason;
- kill -9 the controller -> the vehicle's offboard-loss failsafe (PX4 COM_OF_LOSS_T, default 1 s, then
  COM_OBL_RC_ACT, set to 4 = Land by the flight) acts within COM_OF_LOSS_T of the last setpoint, seen on a
  second (monitor) link;
- Ctrl-C (SIGINT) the controller -> it lands, disarms, exits 130.
Lockstep: after the controller dies the vehicle free-runs in real time (docs/sim_vehicle.md, step 4), so the
failsafe timing is measured on the vehicle's clock (time_boot_ms), never on our wall clock.
"""
from __future__ import annotations

import math
import os
import re
import signal
import threading
import time

import pytest

from flyhelpers import Flight


def _kill9(p):
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def test_vehicle_killed_mid_flight_controller_exits_with_reason(tmp_path):
    with Flight(tmp_path, "px4", "attitude", fly_extra=("--min-step-s", "20", "--stale-s", "0.5")) as f:
        assert f.err.wait_for("offboard -> step", 60) is not None, f.err.text()
        time.sleep(0.2)                               # well inside the 20 s step (lockstep: a few s of sim time)
        _kill9(f.vehicle)
        t_kill = time.monotonic()
        rc = f.wait(60)
        t_abort = f.err.wait_for("ABORT", 1)
        err = f.err.text()
    assert rc == 1, err
    m = re.search(r"telemetry stale: no ATTITUDE/LOCAL_POSITION_NED for ([0-9.]+) s \(limit 0.5 s\)", err)
    assert m, err
    # noticed at the first loop pass after the 0.5 s limit (the loop wakes at least every 50 ms; the generous
    # upper bound only allows for a heavily loaded CI machine not scheduling us -- not a speed assertion)
    assert 0.5 <= float(m.group(1)) <= 2.0, m.group(0)
    assert t_abort is not None and t_abort - t_kill < 10.0           # generous: a loaded CI machine
    assert "step -> hold" not in err                                   # it really was mid-flight


class Monitor:
    """Drains a second link of the vehicle in a thread: (arrival order) ATTITUDE times, STATUSTEXTs, modes."""

    def __init__(self, conn):
        self.conn = conn
        self.events: list = []              # (wall, kind, value)
        self.stop = False
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        asked = False
        while not self.stop:
            for m in self.conn.poll(0.05):
                ty = m.get_type()
                now = time.monotonic()
                if not asked and ty == "HEARTBEAT" and m.get_srcComponent() == 1:
                    # a lockstep vehicle sends its frames only to the controller's link: ask this (GCS) link for
                    # ATTITUDE every 4 ms (SET_MESSAGE_INTERVAL), so its times resolve the last frame as before
                    self.conn.send(self.conn.mav.command_long_encode(m.get_srcSystem(), 1, 511, 0, 30, 4000,
                                                                     0, 0, 0, 0, 0))
                    asked = True
                if ty == "ATTITUDE":
                    self.events.append((now, "t", m.time_boot_ms / 1000.0))
                elif ty == "STATUSTEXT":
                    self.events.append((now, "text", m.text))
                elif ty == "HEARTBEAT" and m.get_srcComponent() == 1:
                    self.events.append((now, "mode", m.custom_mode))

    def close(self):
        self.stop = True
        self.t.join(2)


def test_controller_killed_mid_flight_vehicle_failsafe_within_com_of_loss_t(tmp_path):
    com_of_loss_t = 1.0                                   # the vehicle's default (PX4-PARAMS)
    # COM_OBL_RC_ACT = 4 (Land) set by quadlink itself: a PX4 INT32 parameter, so PARAM_SET goes bytewise
    with Flight(tmp_path, "px4", "attitude", monitor=True,
                fly_extra=("--hold", "30", "--param", "COM_OBL_RC_ACT=4")) as f:
        mon = Monitor(f.monitor_conn)
        try:
            assert f.err.wait_for("step -> hold", 60) is not None, f.err.text()
            time.sleep(0.2)
            _kill9(f.fly)
            t_kill = time.monotonic()
            # lockstep timeout (1 s wall) + COM_OF_LOSS_T (1 s of vehicle time in real time) + margin
            deadline = t_kill + 15.0
            while time.monotonic() < deadline and not any(k == "text" and "Failsafe" in v
                                                          for _, k, v in list(mon.events)):
                time.sleep(0.05)
            time.sleep(0.5)
        finally:
            mon.close()
    ev = mon.events
    i_fs = next((i for i, (_, k, v) in enumerate(ev) if k == "text" and "Failsafe" in v), None)
    assert i_fs is not None, "no failsafe STATUSTEXT from the vehicle"
    times = [(w, v) for w, k, v in ev if k == "t"]
    # the last setpoint's frame: the vehicle's clock stops when the controller dies (lockstep), then free-runs
    before_kill = [v for w, v in times if w <= t_kill + 0.05]
    t_last = max(before_kill)
    # the failsafe fired between the vehicle times of the ATTITUDEs around its STATUSTEXT (the monitor link
    # gets the default 50 Hz ATTITUDE stream, so the bracket is <= 20 ms wide)
    t_lo = max(v for _, k, v in ev[:i_fs] if k == "t")
    t_hi = min(v for _, k, v in ev[i_fs:] if k == "t")
    period, bracket = 0.004, 0.02
    assert t_hi - t_lo <= bracket + 1e-6
    # acts within COM_OF_LOSS_T of the last setpoint (one control period granularity) -- and not before
    assert t_hi - t_last <= com_of_loss_t + period + bracket, (t_last, t_lo, t_hi)
    assert t_lo - t_last >= com_of_loss_t - period - bracket, (t_last, t_lo, t_hi)
    # and it acted: COM_OBL_RC_ACT = 4 -> Land (PX4 AUTO.LAND = main 4, sub 6)
    assert "parameter COM_OBL_RC_ACT = 4" in f.err.text()
    modes_after = [v for _, k, v in ev[i_fs:] if k == "mode"]
    assert modes_after and modes_after[-1] == (4 << 16) | (6 << 24), modes_after


@pytest.mark.realtime
def test_ctrl_c_lands_then_exits(tmp_path):
    with Flight(tmp_path, "ardupilot", "rates", fly_extra=("--param", "GUID_OPTIONS=8", "--min-step-s", "20")) as f:
        assert f.err.wait_for("offboard -> step", 60) is not None, f.err.text()
        time.sleep(0.3)
        f.fly.send_signal(signal.SIGINT)
        rc = f.wait(90)
        err = f.err.text()
    assert rc == 130, err
    assert "interrupted (Ctrl-C)" in err and "landed after Ctrl-C" in err, err
    last = f.vehicle_rows()[-1]
    assert float(last[3 + 6]) < 0.05 and last[2] == "0", last         # on the ground, disarmed


def test_mode_change_by_another_client_ends_the_flight_without_fighting(tmp_path):
    """A GCS (here: a second client on the vehicle's other link) switches the vehicle to Hold mid-flight:
    quadlink must notice from the HEARTBEAT, stop, and exit non-zero naming the new mode; no land request."""
    with Flight(tmp_path, "px4", "attitude", monitor=True, fly_extra=("--min-step-s", "20")) as f:
        gcs = f.monitor_conn
        assert gcs.wait_message("HEARTBEAT", 30) is not None          # the vehicle is now a peer of this link
        assert f.err.wait_for("offboard -> step", 60) is not None, f.err.text()
        gcs.send(gcs.mav.command_long_encode(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0))   # DO_SET_MODE AUTO.LOITER
        rc = f.wait(60)
        err = f.err.text()
    assert rc == 1, err
    assert "left OFFBOARD (now AUTO.LOITER)" in err, err
    assert "-> land" not in err


def test_refuses_to_take_over_a_vehicle_already_flying(tmp_path, proc):
    """Another client arms the vehicle and takes off; quadlink (without --resume) must refuse before sending a
    single command that changes anything: never arm / take over a vehicle that is in the air."""
    import subprocess

    from conftest import free_udp_port
    from flyhelpers import LineReader, fly_argv, vehicle_argv
    from quadlink.link import MavConnection
    fly_port, gcs_port = free_udp_port(), free_udp_port()
    gcs = MavConnection(f"udpin:127.0.0.1:{gcs_port}", 250, 190)
    try:
        proc(vehicle_argv("px4", [fly_port, gcs_port], lockstep=False, extra=("--speedup", "4")),
             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        assert gcs.wait_message("HEARTBEAT", 30) is not None
        gcs.send(gcs.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))             # arm
        assert gcs.wait_message("COMMAND_ACK", 5, lambda m: m.command == 400 and m.result == 0) is not None
        gcs.send(gcs.mav.command_long_encode(1, 1, 22, 0, 0, 0, 0, math.nan, math.nan, math.nan, 5.0))  # takeoff
        assert gcs.wait_message("COMMAND_ACK", 5, lambda m: m.command == 22 and m.result == 0) is not None
        assert gcs.wait_message("EXTENDED_SYS_STATE", 20, lambda m: m.landed_state == 2) is not None  # IN_AIR
        fly = proc(fly_argv(fly_port, "attitude", tmp_path / "out"), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        err = LineReader(fly.stderr)
        rc = fly.wait(60)
        text = err.text()
    finally:
        gcs.close()
    assert rc == 2, text
    assert "refused before arming" in text and "already armed" in text, text
    assert "-> arm" not in text and "-> stream" not in text
