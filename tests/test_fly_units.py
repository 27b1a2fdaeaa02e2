"""The pure pieces of quadlink.offboard: output refusal rules, pre-arm rules, geofence, parameter decoding,
telemetry pairing and frame conversion, and the command client's retries over a real UDP socket."""
from __future__ import annotations

import math
import struct
import time

import pytest

from quadlink import outputs
from quadlink.offboard import detect
from quadlink.offboard.commands import CommandClient
from quadlink.offboard.params import decode_value
from quadlink.offboard.safety import Fence, prearm_refusal
from quadlink.offboard.telemetry import Heartbeat, Telemetry
from quadlink.link import MavConnection, mavlink

MAV = mavlink.MAVLink(None, 1, 1)


def _msg(m, src=(1, 1)):
    """Pack with the given source ids and decode again: a real wire message with a real header."""
    mav = mavlink.MAVLink(None, *src)
    return mav.decode(bytearray(m.pack(mav)))


def _vehicle(ap, version=None, caps=None, sim=False):
    v = detect.Vehicle(ap, 1, 1, 2, version=version, capabilities=caps)
    v.bundled_sim = sim
    return v


def test_actuator_output_refused_on_px4_1_14_and_later_and_on_ardupilot():
    refusal = outputs.get("actuator").refusal
    r = refusal(_vehicle(detect.PX4, (1, 15, 0), caps=0xFFFF))
    assert r and "PX4 >= 1.14" in r and "1.15.0" in r and "--output attitude" in r
    assert refusal(_vehicle(detect.PX4, (1, 14, 0), caps=1024))          # even with the bit set
    assert refusal(_vehicle(detect.PX4, (1, 13, 3), caps=1024)) is None
    assert "capability bit 1024" in refusal(_vehicle(detect.PX4, (1, 13, 3), caps=0))
    assert "ArduPilot" in refusal(_vehicle(detect.ARDUPILOT, (4, 5, 0), caps=0xFFFF))   # even with the bit set
    assert "AUTOPILOT_VERSION" in refusal(_vehicle(detect.PX4, None, None))
    assert refusal(_vehicle(detect.PX4, (1, 15, 0), caps=0, sim=True)) is None


def test_mode_encoding_and_names():
    assert detect.mode_name(detect.PX4, (6 << 16)) == "OFFBOARD"
    assert detect.mode_name(detect.PX4, (4 << 16) | (3 << 24)) == "AUTO.LOITER"
    assert detect.mode_name(detect.ARDUPILOT, 20) == "GUIDED_NOGPS"
    v = _vehicle(detect.PX4)
    assert v.in_mode(6 << 16, v.offboard_mode()) and not v.in_mode(3 << 16, v.offboard_mode())
    assert v.offboard_mode() == 6 << 16
    a = _vehicle(detect.ARDUPILOT)
    assert a.offboard_mode(gps=True) == 4 and a.offboard_mode(gps=False) == 20
    with pytest.raises(ValueError, match="HEARTBEAT says PX4"):
        detect.from_heartbeat(mavlink.MAV_AUTOPILOT_PX4, 1, 1, 2, forced="ardupilot")
    with pytest.raises(ValueError, match="unsupported autopilot"):
        detect.from_heartbeat(mavlink.MAV_AUTOPILOT_GENERIC, 1, 1, 2)


def _hb(custom_mode, armed=False, status=mavlink.MAV_STATE_STANDBY):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return Heartbeat(_msg(MAV.heartbeat_encode(2, 12, base, custom_mode, status)), 0.0)


def test_prearm_rules():
    v = _vehicle(detect.PX4)
    loiter = (4 << 16) | (3 << 24)
    assert prearm_refusal(v, _hb(loiter), mavlink.MAV_LANDED_STATE_ON_GROUND) is None
    assert "already armed" in prearm_refusal(v, _hb(loiter, armed=True), 1)
    assert "IN_AIR" in prearm_refusal(v, _hb(loiter), mavlink.MAV_LANDED_STATE_IN_AIR)
    assert "ACTIVE" in prearm_refusal(v, _hb(loiter, status=mavlink.MAV_STATE_ACTIVE), None)
    assert "AUTO.MISSION" in prearm_refusal(v, _hb((4 << 16) | (4 << 24)), 1)
    assert "AUTO.RTL" in prearm_refusal(v, _hb((4 << 16) | (5 << 24)), 1)
    a = _vehicle(detect.ARDUPILOT)
    assert prearm_refusal(a, _hb(0), 1) is None                      # STABILIZE
    assert "RTL" in prearm_refusal(a, _hb(6), 1)
    assert "no heartbeat" in prearm_refusal(a, None, 1)


def test_geofence():
    f = Fence(box_m=20.0, ceiling_m=15.0)
    assert f.check((0, 0, 0), (10, 10, 10)) is None
    assert "ceiling" in f.check((0, 0, 0), (0, 0, 16))
    assert "box" in f.check((5, 0, 0), (-16, 0, 3))
    assert "floor" in f.check((0, 0, 0), (0, 0, -1))
    assert "not finite" in f.check((0, 0, 0), (0, math.nan, 1))


def test_param_decoding_bytewise_vs_c_cast():
    as_float = struct.unpack("<f", struct.pack("<i", 8))[0]
    assert decode_value(as_float, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True) == 8          # PX4
    assert decode_value(8.0, mavlink.MAV_PARAM_TYPE_INT32, bytewise=False) == 8              # ArduPilot
    assert decode_value(0.5, mavlink.MAV_PARAM_TYPE_REAL32, bytewise=True) == 0.5
    big = struct.unpack("<f", struct.pack("<I", 0xFFFFFFF0))[0]                              # a UINT32 bit pattern
    assert decode_value(big, mavlink.MAV_PARAM_TYPE_UINT32, bytewise=True) == 0xFFFFFFF0
    assert decode_value(big, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True) == -16
    from quadlink import autopilots                        # the profiles decode INT32 with the same function
    for name, wire in (("px4", as_float), ("ardupilot", 8.0)):
        assert autopilots.by_name(name).decode_int(wire) == 8


def test_telemetry_pairs_attitude_with_position_of_the_same_time_and_converts_frames():
    tel = Telemetry()
    tel.handle(_msg(MAV.heartbeat_encode(2, 12, 1, 0, 3)), 0.0)
    # NED (1, -2, -3) = paper (1, 2, 3); NED pitch +0.1 (nose up) = paper theta -0.1; NED yaw 0.2 = paper psi -0.2
    tel.handle(_msg(MAV.attitude_encode(1000, 0.05, 0.1, 0.2, 0.01, 0.02, 0.03)), 1.0)
    assert not tel.take_sample(1.0)                 # its LOCAL_POSITION_NED twin has not arrived yet
    tel.handle(_msg(MAV.local_position_ned_encode(1000, 1.0, -2.0, -3.0, 0.5, -0.5, -1.0)), 1.001)
    assert tel.take_sample(1.001) and not tel.take_sample(1.001)
    s = tel.state
    assert (s[8], s[10], s[6]) == pytest.approx((1.0, 2.0, 3.0))
    assert (s[9], s[11], s[7]) == pytest.approx((0.5, 0.5, 1.0))
    assert (s[0], s[2], s[4]) == pytest.approx((0.05, -0.1, -0.2), abs=1e-6)
    assert (s[1], s[3], s[5]) == pytest.approx((0.01, -0.02, -0.03), abs=1e-6)
    assert tel.t_s == 1.0 and tel.paired
    # a vehicle whose streams are stamped independently (PX4): after PAIR_WAIT_S the latest position is used
    tel.handle(_msg(MAV.attitude_encode(1010, 0, 0, 0, 0, 0, 0)), 2.0)
    assert not tel.take_sample(2.0)
    assert tel.take_sample(2.0 + tel.PAIR_WAIT_S + 1e-3)
    # messages from another system or component are ignored
    tel.handle(_msg(MAV.attitude_encode(1020, 0, 0, 0, 0, 0, 0), src=(2, 1)), 3.0)
    tel.handle(_msg(MAV.attitude_encode(1030, 0, 0, 0, 0, 0, 0), src=(1, 191)), 3.0)
    assert tel.att_ms == 1010


def test_command_client_retries_with_confirmation_over_udp():
    """An autopilot that never answers: the command goes out 1 + 3 times, confirmation 0, 1, 2, 3, then gives up."""
    silent = MavConnection("udpin:127.0.0.1:0", 1, 1)
    port = silent.local_address[1]
    us = MavConnection(f"udpout:127.0.0.1:{port}", 245, 191)
    try:
        cc = CommandClient(us, 1, 1, timeout_s=0.05, retries=3)
        c = cc.send(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, now=time.monotonic())
        got = []
        deadline = time.monotonic() + 5.0
        while not c.done and time.monotonic() < deadline:
            for m in silent.poll(0.01):
                if m.get_type() == "COMMAND_LONG":
                    got.append((m.command, m.confirmation, m.param1, m.target_system, m.target_component))
            cc.service(time.monotonic())
        for m in silent.poll(0.05):
            if m.get_type() == "COMMAND_LONG":
                got.append((m.command, m.confirmation, m.param1, m.target_system, m.target_component))
        assert c.done and c.timed_out and not c.accepted and "no COMMAND_ACK after 4 tries" in c.describe()
        assert [g[1] for g in got] == [0, 1, 2, 3] and all(g[0] == 400 and g[2] == 1.0 and g[3:] == (1, 1)
                                                          for g in got)
        # an ACK from the autopilot for us ends the wait; a DENIED result carries its name
        c2 = cc.send(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, now=time.monotonic())
        silent.poll(0.05)
        silent.send(silent.mav.command_ack_encode(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_DENIED, 0, 0,
                                                  245, 191))
        deadline = time.monotonic() + 2.0
        while not c2.done and time.monotonic() < deadline:
            for m in us.poll(0.01):
                cc.handle(m, time.monotonic())
        assert c2.done and not c2.timed_out and c2.describe() == "DO_SET_MODE: DENIED"
    finally:
        silent.close()
        us.close()


@pytest.mark.parametrize("output", ["attitude", "rates", "actuator"])
def test_encoder_refuses_non_finite_setpoints_and_keeps_the_last_valid_message(output):
    """A NaN/Inf from the controller never reaches the wire: the encoder raises FlightAbort (the flight then
    lands), and the message object still holds the last valid setpoint."""
    from quadlink.offboard.offboard import SetpointEncoder
    from quadlink.offboard.safety import FlightAbort
    from quadlink.link import MavConnection
    from quadlink.core.params import load_airframe
    af = load_airframe()
    conn = MavConnection("udpin:127.0.0.1:0", 245, 191)
    try:
        enc = SetpointEncoder(output, conn.mav, 1, 1, af, af.thrust_max_N)
        good = {"attitude": lambda: enc.attitude(10, 0.1, -0.05, 0.2, 6.0),
                "rates": lambda: enc.rates(10, 0.1, -0.05, 0.2, 6.0),
                "actuator": lambda: enc.actuator(10_000, (6.0, 0.01, -0.01, 0.001))}[output]
        msg = good()
        before = msg.pack(conn.mav)
        for bad in (float("nan"), float("inf"), -float("inf")):
            call = {"attitude": lambda: enc.attitude(20, bad, 0.0, 0.0, 6.0),
                    "rates": lambda: enc.rates(20, 0.0, bad, 0.0, 6.0),
                    "actuator": lambda: enc.actuator(20_000, (6.0, 0.0, bad, 0.0))}[output]
            with pytest.raises(FlightAbort, match="non-finite"):
                call()
            assert msg.pack(conn.mav) == before                 # the last valid setpoint, byte for byte
    finally:
        conn.close()
