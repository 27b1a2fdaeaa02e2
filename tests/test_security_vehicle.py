"""Faulty and hostile peers of sim_vehicle, round 2 (issue 11 items 4-9), real processes over UDP/TCP on 127.0.0.1.

TCP clients that never read (or read slowly) cannot stall the vehicle and are dropped and counted; the number of
TCP clients is capped; in lockstep exactly one frame is in flight whatever the controller or an intruder does;
PARAM_SET with the wrong param_type is refused (PX4); SET_MODE to system 0 is a broadcast; out-of-range message
ids get a clean COMMAND_ACK.
"""
from __future__ import annotations

import math
import re
import socket
import struct
import time

import pytest

from conftest import free_tcp_port, free_udp_port
from quadlink.link import MavConnection, mavlink as ml
from faultkit import Gcs, VehicleProc

pytestmark = pytest.mark.process
EXTRA_RE = re.compile(r"tcp clients dropped (\d+) refused (\d+), params refused (\d+)")


def extra(veh) -> dict:
    m = EXTRA_RE.search(veh.text())
    assert m, veh.text()[-2000:]
    return dict(zip(("tcp_dropped", "tcp_refused", "params_refused"), map(int, m.groups())))


def tcp_client(port: int, rcvbuf: int = 4096) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.connect(("127.0.0.1", port))
    return s


# ---------------------------------------------------------------------------------------------- items 4 and 5
# Judged on what arrives in time (the wall-clock gap between UDP telemetry arrivals): `realtime`, so `make test` runs
# it alone at the real-time part's priority. In the parallel part, two clean-clone suites side by side on 2 cores
# (load 15) starved the vehicle or this test's reader to gaps of 1.17 and 1.97 s (session 13, docs/testing.md).
@pytest.mark.realtime
def test_tcp_clients_that_do_not_read_never_stall_the_vehicle(tmp_path):
    """Item 4: four TCP clients that never read and one that reads 2 KB every 0.1 s, on a link whose streams
    one of them raised to 1 kHz (~250 KB/s): the vehicle's UDP telemetry keeps flowing (no wall gap near the
    1 s a blocking send took), the five are dropped and counted, a client that reads everything stays."""
    tport = free_tcp_port()
    gcs = Gcs()
    veh = VehicleProc(tmp_path, "--out", f"tcpin:127.0.0.1:{tport}", "--out", f"udpout:127.0.0.1:{gcs.port}")
    socks = []
    good = None
    try:
        veh.wait_started()
        assert gcs.pump(10.0, until=lambda: bool(gcs.heartbeats))
        good = MavConnection(f"tcp:127.0.0.1:{tport}", 255, 190)
        assert good.wait_message("HEARTBEAT", 5.0) is not None
        socks = [tcp_client(tport) for _ in range(5)]
        mav = ml.MAVLink(None, 250, 1)
        for name in ("ATTITUDE", "LOCAL_POSITION_NED", "HIGHRES_IMU", "ACTUATOR_OUTPUT_STATUS", "ODOMETRY",
                     "ATTITUDE_QUATERNION", "SYS_STATUS", "EXTENDED_SYS_STATE"):
            mid = getattr(ml, "MAVLINK_MSG_ID_" + name)
            socks[0].sendall(mav.command_long_encode(1, 1, ml.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 1000,
                                                     0, 0, 0, 0, 0).pack(mav))
        arrivals, good_rx = [], 0
        t_end = time.monotonic() + 10.0
        next_read = 0.0
        while time.monotonic() < t_end:
            for m in gcs.conn.poll(0.01):
                if m.get_type() == "ATTITUDE":
                    arrivals.append(time.monotonic())
            good_rx += len(good.poll(0.0))
            if time.monotonic() >= next_read:       # the slow reader: 2 KB per 0.1 s
                next_read = time.monotonic() + 0.1
                try:
                    socks[4].setblocking(False)
                    socks[4].recv(2048)
                except OSError:
                    pass
        gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    finally:
        for s in socks:
            s.close()
        if good is not None:
            good.close()
        veh.stop()
        gcs.close()
    assert len(arrivals) > 100 and max(gaps) < 0.75, f"vehicle stalled: max UDP telemetry gap {max(gaps):.2f} s"
    e = extra(veh)
    assert e["tcp_dropped"] == 5, e          # the 4 that never read and the slow one; not the good client
    assert good_rx > 1000 and veh.summary()["handler_errors"] == 0


def test_tcp_connection_cap_default_and_option(tmp_path):
    """Item 5: at most --max-tcp-clients (default 8) at once; the rest are closed at once and counted; a slot
    freed by a leaving client is taken by the next one."""
    for args, cap in (((), 8), (("--max-tcp-clients", "3"), 3)):
        tport = free_tcp_port()
        veh = VehicleProc(tmp_path, "--out", f"tcpin:127.0.0.1:{tport}", *args, name=f"vehicle{cap}")
        socks = []
        try:
            veh.wait_started()
            for _ in range(cap):
                socks.append(tcp_client(tport, 1 << 16))
                time.sleep(0.05)                 # accepted in order
            time.sleep(0.5)
            extra_socks = [tcp_client(tport, 1 << 16) for _ in range(4)]
            for s in socks + extra_socks:
                s.settimeout(5.0)
            closed = 0
            for s in extra_socks:               # closed by the vehicle: recv() returns b"" (after no data)
                try:
                    while s.recv(65536):
                        pass
                    closed += 1
                except TimeoutError:
                    pass
            alive = sum(1 for s in socks if s.recv(65536))
            if cap == 3:                         # probe: slots free up when clients leave
                socks.pop().close()
                time.sleep(0.3)
                late = tcp_client(tport, 1 << 16)
                socks.append(late)
                late.settimeout(5.0)
                assert late.recv(65536), "a client in a freed slot got nothing"
        finally:
            for s in socks:
                s.close()
            veh.stop()
        assert closed == 4 and alive == cap, (closed, alive, cap)
        assert extra(veh)["tcp_refused"] == 4


# ---------------------------------------------------------------------------------------------- item 6
class FrameController:
    """A naive lockstep controller on a udpin port: answers every frame it receives, oldest first (what a
    controller with a backlog does); `backlog` = frames waiting unanswered when it answers."""

    def __init__(self, port: int, sysid=245, compid=191):
        self.c = MavConnection(f"udpin:127.0.0.1:{port}", sysid, compid)
        self.answered: set = set()
        self.backlogs: list = []
        self.newest = -1

    def pump(self, duration_s: float, answer: bool = True) -> None:
        t_end = time.monotonic() + duration_s
        while time.monotonic() < t_end:
            frames = [m.time_boot_ms for m in self.c.poll(0.02) if m.get_type() == "LOCAL_POSITION_NED"]
            if not answer:
                continue
            todo = sorted(t for t in set(frames) if t not in self.answered)
            for i, t in enumerate(todo):
                self.backlogs.append(len(todo) - 1 - i)
                self.answered.add(t)
                self.newest = max(self.newest, t)
                self.c.send(self.c.mav.set_position_target_local_ned_encode(t, 1, 1, 1, 0x09F8, 0, 0, -2.0,
                                                                            0, 0, 0, 0, 0, 0, 0, 0))

    def in_flight(self, hold_s: float = 0.3) -> int:
        """Stop answering for hold_s (< --lockstep-timeout) and count the new frames that still arrive: the
        frames the vehicle had in flight (one: the answer to our last answer)."""
        t_end = time.monotonic() + hold_s
        new = set()
        while time.monotonic() < t_end:
            new |= {m.time_boot_ms for m in self.c.poll(0.02) if m.get_type() == "LOCAL_POSITION_NED"}
        new -= self.answered
        todo = sorted(new)
        for t in todo:                           # answer them (in order) so lockstep goes on
            self.answered.add(t)
            self.c.send(self.c.mav.set_position_target_local_ned_encode(t, 1, 1, 1, 0x09F8, 0, 0, -2.0,
                                                                        0, 0, 0, 0, 0, 0, 0, 0))
        return len(todo)

    def close(self):
        self.c.close()


def _lockstep_vehicle(tmp_path, port, *extra_outs):
    veh = VehicleProc(tmp_path, "--lockstep", "--out", f"udpout:127.0.0.1:{port}", *extra_outs)
    veh.wait_started()
    return veh


# Judged on wall time (lockstep frames per wall second / the vehicle's 1 s wall lockstep timeout): realtime (session 15's clean-clone pair, load 11-14, failed it).
@pytest.mark.realtime
def test_lockstep_controller_freeze_leaves_no_backlog(tmp_path):
    """Item 6: the controller stops reading for 1.6 s (the vehicle free-runs after 1 s), then drains its socket
    answering every queued frame in order. Only the answer to the vehicle's current frame advances it, so
    after the drain exactly one frame is in flight again: when we hold our answer, at most one new frame
    arrives (before the fix every answer to a queued frame advanced the vehicle, and the ~150 extra frames
    stayed in flight for good), and the last answers are to consecutive frames. Counted in frames, not in
    wall time, so it holds at any machine load."""
    port = free_udp_port()
    ctl = FrameController(port)
    veh = _lockstep_vehicle(tmp_path, port)
    try:
        ctl.pump(3.0)
        assert len(ctl.answered) > 100
        time.sleep(1.6)                          # frozen (not reading): the socket fills with free-run frames
        ctl.backlogs.clear()
        ctl.pump(2.0)                            # drain, then steady lockstep
        held = [ctl.in_flight() for _ in range(3)]
        ctl.pump(1.0)
    finally:
        ctl.close()
        veh.stop()
    assert max(held) <= 1, f"frames in flight after the freeze: {held}"
    answered = sorted(ctl.answered)
    last = answered[-50:]
    assert all(b - a == 4 for a, b in zip(last, last[1:])), last


# Judged on wall time (lockstep frames per wall second / the vehicle's 1 s wall lockstep timeout): realtime (session 15's clean-clone pair, load 11-14, failed it).
@pytest.mark.realtime
def test_lockstep_intruder_streaming_before_arm_leaves_no_backlog(tmp_path):
    """Item 6: an intruder that sees the frames too streams setpoints for 1 s before ARM (its own ids; 10 per
    frame: the current frame's time, older frames' times, its own clock), racing the controller; once it stops,
    the controller has at most one frame in flight again."""
    port, iport = free_udp_port(), free_udp_port()
    ctl = FrameController(port)
    intruder = MavConnection(f"udpin:127.0.0.1:{iport}", 66, 1)
    veh = _lockstep_vehicle(tmp_path, port, "--out", f"udpout:127.0.0.1:{iport}")
    try:
        ctl.pump(1.0)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            ctl.pump(0.01)
            for m in intruder.poll(0.0):
                if m.get_type() == "LOCAL_POSITION_NED":
                    own = int(time.monotonic() * 1000) % 100000
                    for t in (0, 0, -4, -8, -12, 0, -400, -40, 0, None):
                        intruder.send(intruder.mav.set_attitude_target_encode(
                            own if t is None else max(0, m.time_boot_ms + t), 1, 1, 0x07, [1, 0, 0, 0], 0, 0, 0,
                            1.0))
        ctl.pump(1.0)                            # the vehicle works off what the intruder queued
        ctl.backlogs.clear()
        ctl.pump(1.0)
        held = [ctl.in_flight() for _ in range(3)]
    finally:
        ctl.close()
        intruder.close()
        veh.stop()
    assert len(ctl.backlogs) > 50 and max(ctl.backlogs) <= 1, max(ctl.backlogs)
    assert max(held) <= 1, f"frames in flight after the intruder: {held}"
    assert re.search(r"ignored, the current frame is", veh.text())


# ---------------------------------------------------------------------------------------------- items 7-9
class Client:
    def __init__(self, port):
        self.c = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)

    def cmd(self, command, *p, timeout_s=3.0):
        p = list(p) + [0.0] * (7 - len(p))
        self.c.send(self.c.mav.command_long_encode(1, 1, command, 0, *p))
        m = self.c.wait_message("COMMAND_ACK", timeout_s, lambda m: m.command == command)
        return None if m is None else m.result

    def param(self, name: bytes, value: float, ptype: int):
        self.c.send(self.c.mav.param_set_encode(1, 1, name, value, ptype))
        return self.c.wait_message("PARAM_VALUE", 3.0, lambda m: m.param_id == name.decode())


def bits(i: int) -> float:
    return struct.unpack("<f", struct.pack("<i", i))[0]


def as_int(f: float) -> int:
    return struct.unpack("<i", struct.pack("<f", f))[0]


def test_param_set_type_mismatch_refused_with_current_value(tmp_path):
    """Item 7 (PX4 mavlink_parameters.cpp: only (INT32, INT32) and (FLOAT, REAL32)): COM_OBL_RC_ACT as REAL32 6.6
    and COM_OF_LOSS_T as INT32 5 are refused with the unchanged PARAM_VALUE and counted; typed right, both set."""
    port = free_udp_port()
    veh = VehicleProc(tmp_path, "--out", f"udpin:127.0.0.1:{port}")
    c = Client(port)
    try:
        veh.wait_started()
        pv = c.param(b"COM_OBL_RC_ACT", 6.6, ml.MAV_PARAM_TYPE_REAL32)
        assert pv is not None and pv.param_type == ml.MAV_PARAM_TYPE_INT32 and as_int(pv.param_value) == 0
        pv = c.param(b"COM_OF_LOSS_T", bits(5), ml.MAV_PARAM_TYPE_INT32)
        assert pv is not None and pv.param_type == ml.MAV_PARAM_TYPE_REAL32 and pv.param_value == 1.0
        pv = c.param(b"COM_OBL_RC_ACT", bits(4), ml.MAV_PARAM_TYPE_INT32)
        assert as_int(pv.param_value) == 4
        pv = c.param(b"COM_OF_LOSS_T", 2.5, ml.MAV_PARAM_TYPE_REAL32)
        assert pv.param_value == 2.5
        pv = c.param(b"COM_OF_LOSS_T", 4.0, ml.MAV_PARAM_TYPE_REAL64)    # probe: PX4 takes REAL32 only
        assert pv.param_value == 2.5
    finally:
        c.c.close()
        veh.stop()
    assert extra(veh)["params_refused"] == 3
    assert len(re.findall(r"PARAM_SET refused: .*does not match", veh.text())) >= 1


def test_set_mode_to_system_zero_is_broadcast(tmp_path):
    """Item 8: SET_MODE with target_system 0 (broadcast) changes the mode and is acknowledged."""
    port = free_udp_port()
    gcs = Gcs()
    veh = VehicleProc(tmp_path, "--out", f"udpin:127.0.0.1:{port}", "--out", f"udpout:127.0.0.1:{gcs.port}")
    c = Client(port)
    try:
        veh.wait_started()
        assert gcs.pump(10.0, until=lambda: bool(gcs.heartbeats))
        posctl = (3 << 16)                                   # PX4 POSCTL
        c.c.send(c.c.mav.set_mode_encode(0, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, posctl))
        ack = c.c.wait_message("COMMAND_ACK", 3.0, lambda m: m.command == ml.MAVLINK_MSG_ID_SET_MODE)
        assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED
        assert gcs.pump(3.0, until=lambda: gcs.custom_mode == posctl), hex(gcs.custom_mode or 0)
        c.c.send(c.c.mav.set_mode_encode(7, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16 | 3 << 24))
        own = MavConnection(f"udpout:127.0.0.1:{port}", 1, 1)      # probe: our own ids as sender = a loop
        own.send(own.mav.set_mode_encode(0, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16 | 3 << 24))
        own.close()
        gcs.pump(1.0)
        assert gcs.custom_mode == posctl                      # system 7 is not us; our own ids are a loop
    finally:
        c.c.close()
        veh.stop()
        gcs.close()


@pytest.mark.parametrize("command", [ml.MAV_CMD_GET_MESSAGE_INTERVAL, ml.MAV_CMD_SET_MESSAGE_INTERVAL,
                                     ml.MAV_CMD_REQUEST_MESSAGE])
def test_out_of_range_message_ids_get_a_clean_refusal(tmp_path, command):
    """Item 9: message ids above 65535, negative, fractional, NaN or unknown are DENIED (no MESSAGE_INTERVAL, no
    handler error); a known id still works."""
    port = free_udp_port()
    veh = VehicleProc(tmp_path, "--out", f"udpin:127.0.0.1:{port}")
    c = Client(port)
    try:
        veh.wait_started()
        for mid in (70000.0, 1e30, -1.0, 30.5, math.nan, 16777215.0, 60000.0):
            assert c.cmd(command, mid, 20000) == ml.MAV_RESULT_DENIED, mid
        if command == ml.MAV_CMD_SET_MESSAGE_INTERVAL:
            assert c.cmd(command, ml.MAVLINK_MSG_ID_ATTITUDE, 1e30) == ml.MAV_RESULT_DENIED
        c.c.send(c.c.mav.command_long_encode(1, 1, command, 0, ml.MAVLINK_MSG_ID_ATTITUDE, 20000, 0, 0, 0, 0, 0))
        got = []
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            got += [m for m in c.c.poll(0.02) if m.get_type() in ("COMMAND_ACK", "MESSAGE_INTERVAL")]
        assert [m.result for m in got if m.get_type() == "COMMAND_ACK"] == [ml.MAV_RESULT_ACCEPTED]
        if command == ml.MAV_CMD_GET_MESSAGE_INTERVAL:
            assert [m.message_id for m in got if m.get_type() == "MESSAGE_INTERVAL"] == [ml.MAVLINK_MSG_ID_ATTITUDE]
    finally:
        c.c.close()
        veh.stop()
    assert veh.summary()["handler_errors"] == 0
