"""Target filtering and the takeover rule, with real processes over UDP on 127.0.0.1.

Rules (docs/reliability.md): a command, setpoint or parameter write is acted on only if target_system is 0
(broadcast) or ours and target_component is 0 (all components) or ours (1); packets that carry the vehicle's
own sysid/compid as sender are loops and ignored. While a controller streams offboard setpoints in flight,
setpoints from any other sender are ignored until that stream has been lost for COM_OF_LOSS_T.
"""
from __future__ import annotations

import math
import time

import pytest

from conftest import free_udp_port
from testkit.fuzz import _q_from_euler
from quadlink.link import MavConnection, mavlink
from faultkit import PX4_OFFBOARD, Gcs, VehicleProc, ned_target, procs, start_pair  # noqa: F401 (fixture)


def arm(conn, ts, tc, value=1.0):
    conn.send(conn.mav.command_long_encode(ts, tc, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, value, 0, 0, 0, 0, 0, 0))


def acks(conn, duration_s):
    out = []
    t_end = time.monotonic() + duration_s
    while time.monotonic() < t_end:
        out += [m for m in conn.poll(0.02) if m.get_type() == "COMMAND_ACK"]
    return out


def read_param(conn, name, timeout_s=2.0):
    conn.send(conn.mav.param_request_read_encode(1, 1, name.encode(), -1))
    m = conn.wait_message("PARAM_VALUE", timeout_s, lambda m: m.param_id == name)
    assert m is not None, f"no PARAM_VALUE {name}"
    return m.param_value


def test_commands_params_and_modes_for_others_are_not_acted_on_broadcasts_are(tmp_path, procs):
    port = free_udp_port()
    gcs = Gcs()
    procs.append(gcs)
    veh = VehicleProc(tmp_path, "--out", f"udpin:127.0.0.1:{port}", "--out", f"udpout:127.0.0.1:{gcs.port}")
    procs.append(veh)
    veh.wait_started()
    c = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)
    loop = MavConnection(f"udpout:127.0.0.1:{port}", 1, 1)         # claims to be the vehicle itself
    try:
        assert gcs.pump(5.0, until=lambda: bool(gcs.heartbeats))
        mode0 = gcs.custom_mode
        c.send(c.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        loss0 = read_param(c, "COM_OF_LOSS_T")
        # for system 2, for component 5 of system 1, and from the vehicle's own ids: all ignored
        arm(c, 2, 1)
        arm(c, 1, 5)
        arm(loop, 1, 1)
        c.send(c.mav.param_set_encode(2, 1, b"COM_OF_LOSS_T", 7.0, mavlink.MAV_PARAM_TYPE_REAL32))
        c.send(c.mav.param_set_encode(1, 42, b"COM_OF_LOSS_T", 7.0, mavlink.MAV_PARAM_TYPE_REAL32))
        c.send(c.mav.set_mode_encode(2, 1, 0x06040000))
        c.send(c.mav.command_long_encode(1, 9, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6, 0, 0, 0, 0))
        assert acks(c, 1.0) == [] and acks(loop, 0.1) == []
        gcs.pump(0.3)
        assert not gcs.armed and gcs.custom_mode == mode0
        assert read_param(c, "COM_OF_LOSS_T") == pytest.approx(loss0)
        # component broadcast (1, 0) and system broadcast (0, 0) are acted on
        arm(c, 1, 0)
        a = acks(c, 1.5)
        assert [m.result for m in a] == [mavlink.MAV_RESULT_ACCEPTED]
        assert gcs.pump(2.0, until=lambda: gcs.armed)
        arm(c, 0, 0, 0.0)
        assert [m.result for m in acks(c, 1.5)] == [mavlink.MAV_RESULT_ACCEPTED]
        assert gcs.pump(2.0, until=lambda: not gcs.armed)
        c.send(c.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 2.5, mavlink.MAV_PARAM_TYPE_REAL32))
        time.sleep(0.2)
        assert read_param(c, "COM_OF_LOSS_T") == pytest.approx(2.5)      # the addressed write does apply
    finally:
        c.close()
        loop.close()
    veh.stop()
    s = veh.summary()
    assert s["ignored"] >= 7, s             # 3 ARMs, 2 PARAM_SETs, SET_MODE, DO_SET_MODE
    assert s["handler_errors"] == 0


@pytest.mark.realtime
def test_second_sender_cannot_take_over_a_flight_in_progress(tmp_path, procs):
    target = (0.0, 0.0, 3.0)
    fly, veh, gcs = start_pair(tmp_path, procs, fly_args=["--target", *target, "--hold", "2", "--no-land"],
                               report=False)
    fly.wait_for(r"offboard -> step", 20.0)
    # the intruder: valid setpoints to the vehicle (and to its component broadcast) from system 200
    intruder = MavConnection(f"udpout:127.0.0.1:{veh.local_ports[0]}", 200, 1)
    sent = 0
    hold_err = []                                 # distance to the target while fly holds there
    n_pos_at_hold = None                          # positions heard on the GCS link before the hold began
    try:
        q = _q_from_euler(1.0, 0.0, 0.0)          # 57 degrees of roll, full thrust
        t_end = time.monotonic() + 8.0
        while time.monotonic() < t_end and "hold -> " not in fly.text():
            intruder.send(intruder.mav.set_attitude_target_encode(0, 1, 1, 7, q, 0, 0, 0, 1.0))
            intruder.send(intruder.mav.set_position_target_local_ned_encode(0, 1, 0, 1, 0x0DF8, 30.0, 30.0, -20.0,
                                                                            0, 0, 0, 0, 0, 0, 0, 0))
            sent += 2
            gcs.pump(0.02)
            if n_pos_at_hold is None and "step -> hold" in fly.text():
                n_pos_at_hold = gcs.n_pos
            # only positions sent after the hold began: the GCS link streams LOCAL_POSITION_NED at a GCS rate, so
            # the last one before it can be a metre or two back along the step (1.79 m seen)
            if n_pos_at_hold is not None and gcs.n_pos > n_pos_at_hold:
                hold_err.append(math.dist(gcs.pos, ned_target(gcs, target)))
    finally:
        intruder.close()
    rc = fly.wait(30.0)
    assert rc == 0, fly.text()[-3000:]
    # 0.3 m: a loaded machine's real-time hold wanders up to ~0.2 m by itself (0.19 m seen with two suites on
    # 2 cores); one intruder setpoint acted on for a control period would not show, but the intruder streams for
    # the whole hold: 57 deg of roll at full thrust is ~16 m/s^2 sideways, metres within the first second
    assert len(hold_err) > 20 and max(hold_err) < 0.3, hold_err
    veh.stop()
    s = veh.summary()
    assert sent > 100 and s["ignored"] >= sent * 0.9, (sent, s)


def _intrude(intruder, gcs, until, period_s=0.005):
    """Stream valid setpoints (57 deg roll, full thrust; a position 40 m away) until until() is true."""
    q = _q_from_euler(1.0, 0.0, 0.0)
    n = 0
    t_end = time.monotonic() + 30.0
    while not until() and time.monotonic() < t_end:
        intruder.send(intruder.mav.set_attitude_target_encode(0, 1, 1, 7, q, 0, 0, 0, 1.0))
        intruder.send(intruder.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x0DF8, 40.0, 0.0, -20.0,
                                                                        0, 0, 0, 0, 0, 0, 0, 0))
        n += 2
        gcs.pump(period_s)
    return n


# A real-time flight behind the 150 ms round-trip guard: realtime (session 15's clean-clone pair, load 11-14: aborted at 195 ms).
@pytest.mark.realtime
def test_intruder_streaming_before_offboard_never_gets_to_fly(tmp_path, procs):
    """An intruder that streams valid setpoints (57 deg roll, full thrust) from before ARM on, faster than the
    controller. The old rule locked the controller only in OFFBOARD, so whoever sent last before the switch
    got the vehicle. Now the stream holder is locked in as soon as the vehicle is armed and OFFBOARD is granted
    only to it: either the controller keeps control and flies to its target, or its OFFBOARD request is refused
    and it stops before takeoff. The intruder never flies the vehicle (tilt and height watched from outside)."""
    fly, veh, gcs = start_pair(tmp_path, procs, report=False,
                               fly_args=["--target", 0, 0, 2, "--hold", 1, "--no-land"])
    fly.wait_for(r"preflight -> stream", 20.0)
    intruder = MavConnection(f"udpout:127.0.0.1:{veh.local_ports[0]}", 200, 1)
    tilt, height = [], []
    q = _q_from_euler(1.0, 0.0, 0.0)
    try:
        t_end = time.monotonic() + 20.0
        while fly.p.poll() is None and time.monotonic() < t_end:
            intruder.send(intruder.mav.set_attitude_target_encode(0, 1, 1, 7, q, 0, 0, 0, 1.0))
            for m in gcs.conn.poll(0.002):
                if m.get_type() == "ATTITUDE":
                    tilt.append(max(abs(m.roll), abs(m.pitch)))
                elif m.get_type() == "LOCAL_POSITION_NED":
                    height.append(-m.z)
    finally:
        intruder.close()
    rc = fly.wait(10)
    text = fly.text()
    print(f"intruder before OFFBOARD: fly exit {rc}; max tilt {math.degrees(max(tilt)):.1f} deg, max height "
          f"{max(height):.2f} m; {'flew' if rc == 0 else 'refused: ' + text.strip().splitlines()[-1]}")
    assert max(tilt) < math.radians(30), math.degrees(max(tilt))
    if rc == 0:
        assert "step -> hold" in text
    else:
        assert "OFFBOARD" in text and "TEMPORARILY_REJECTED" in text, text[-2000:]
        assert max(height) < 0.3
    veh.stop()
    assert veh.summary()["ignored"] > 0


def test_configured_controller_is_the_only_one_that_steers(tmp_path, procs):
    """sim_vehicle --controller 245:191: an intruder streaming from the start never gets control, and cannot
    switch the vehicle to OFFBOARD for itself."""
    port = free_udp_port()
    gcs = Gcs()
    procs.append(gcs)
    veh = VehicleProc(tmp_path, "--controller", "245:191", "--out", f"udpin:127.0.0.1:{port}",
                      "--out", f"udpout:127.0.0.1:{gcs.port}")
    procs.append(veh)
    veh.wait_started()
    intruder = MavConnection(f"udpout:127.0.0.1:{port}", 200, 1)
    try:
        assert gcs.pump(5.0, until=lambda: bool(gcs.heartbeats))
        for _ in range(60):                       # 0.6 s of intruder stream, then arm + OFFBOARD for itself
            intruder.send(intruder.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.6))
            gcs.pump(0.01)
        arm(intruder, 1, 1)
        intruder.send(intruder.mav.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
        for _ in range(60):
            intruder.send(intruder.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.6))
            gcs.pump(0.01)
        res = {m.command: m.result for m in acks(intruder, 0.5)}
        assert res.get(mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED, res
        assert gcs.custom_mode != PX4_OFFBOARD and gcs.pos[2] > -0.05     # still on the ground
    finally:
        intruder.close()
    veh.stop()
    assert "not the configured controller" in veh.text()
