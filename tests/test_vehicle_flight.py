"""sim_vehicle in-process over real UDP on 127.0.0.1, simulated time driven by the test: take-off, hold, land,
auto-disarm, offboard entry and its failsafes, the takeover rule, every setpoint kind, ArduPilot GUIDED, RTL.
Harness: tests/vehicle_harness.py.
"""
import math

import pytest

from quadlink.link import MavConnection, mavlink as ml
from vehicle_harness import NAN, Harness, ap, att_sp, pos_sp, px4, z_up  # noqa: F401 (fixtures px4, ap)


# ---------------------------------------------------------------- flight
def test_px4_takeoff_hold_land_autodisarm(px4):
    assert px4.cmd(ml.MAV_CMD_NAV_TAKEOFF) == ml.MAV_RESULT_DENIED          # not armed
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert px4.cmd(ml.MAV_CMD_NAV_TAKEOFF, NAN, 0, 0, NAN, NAN, NAN, px4.v.home[2] + 3.0) == 0
    px4.run(5.0)
    assert z_up(px4) == pytest.approx(3.0, abs=0.15) and px4.v.fc.mode == "HOLD"
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ml.MAV_RESULT_DENIED   # in the air
    ext = px4.take("EXTENDED_SYS_STATE")[-1]
    assert ext.landed_state == ml.MAV_LANDED_STATE_IN_AIR
    assert px4.cmd(ml.MAV_CMD_NAV_LAND) == 0
    px4.run(10.0)
    assert z_up(px4) == 0.0 and not px4.v.fc.armed
    assert px4.take("EXTENDED_SYS_STATE")[-1].landed_state == ml.MAV_LANDED_STATE_ON_GROUND


def test_auto_disarm_without_takeoff(px4):
    px4.send(px4.c.mav.param_set_encode(1, 1, b"COM_DISARM_PRFLT", 2.0, ml.MAV_PARAM_TYPE_REAL32))
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    px4.run(1.5)
    assert px4.v.fc.armed
    px4.run(1.0)
    assert not px4.v.fc.armed


def test_px4_offboard_refused_without_stream_then_flies_and_fails_safe(px4):
    assert px4.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ml.MAV_RESULT_TEMPORARILY_REJECTED
    stream = lambda: pos_sp(px4, 1.0, 2.0, -3.0)      # noqa: E731
    px4.run(0.2, stream)
    assert px4.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 6, 0) == 0
    hb = px4.heartbeat()
    assert hb.custom_mode == 6 << 16
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    px4.run(6.0, stream)
    x = px4.v.physics.x
    assert (x[8], -x[10], x[6]) == pytest.approx((1.0, 2.0, 3.0), abs=0.1)     # NED (1, 2, -3)
    # invalid setpoints: rejected and counted, last valid kept
    for bad in (pos_sp(px4, NAN, 0, -3), att_sp(px4, q=(0.9, 0, 0, 0)), att_sp(px4, thrust=1.5),
                pos_sp(px4, 0, 0, -3, mask=0x0C3F)):
        px4.send(bad)
    assert px4.v.rejected_setpoints == 4 and px4.v.fc.setpoint.pos == pytest.approx((1.0, -2.0, 3.0))
    # stream stops: after COM_OF_LOSS_T (1 s) -> COM_OBL_RC_ACT 0 -> hold
    px4.run(0.8)
    assert px4.v.fc.mode == "OFFBOARD"
    px4.run(0.5)
    assert px4.v.fc.mode == "HOLD" and px4.v.fc.armed
    assert px4.heartbeat().custom_mode == (4 << 16) | (3 << 24)
    assert z_up(px4) == pytest.approx(3.0, abs=0.2)


def test_px4_offboard_loss_action_land(px4):
    px4.v.params.set_si("obl_act", 4)
    stream = lambda: pos_sp(px4, 0, 0, -2.0)          # noqa: E731
    px4.run(0.2, stream)
    assert px4.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 6, 0) == 0
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    px4.run(4.0, stream)
    px4.run(1.5)
    assert px4.v.fc.mode == "LAND"
    px4.run(8.0)
    assert z_up(px4) == 0.0 and not px4.v.fc.armed


def test_second_sender_cannot_take_over(px4):
    stream = lambda: pos_sp(px4, 0, 0, -2.0)          # noqa: E731
    px4.run(0.2, stream)
    px4.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    px4.run(3.0, stream)
    intruder = MavConnection(f"udpout:127.0.0.1:{px4.v.links[0].local_address[1]}", 66, 1)
    try:
        intruder.send(intruder.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x09F8, 0, 0, -20,
                                                                        0, 0, 0, 0, 0, 0, 0, 0))
        px4.run(2.0, stream)
    finally:
        intruder.close()
    assert z_up(px4) == pytest.approx(2.0, abs=0.1) and px4.v.fc.setpoint.source == (255, 190)


def test_attitude_and_rates_and_actuator_setpoints_px4(px4):
    hover = px4.v.params.airframe.hover_throttle
    stream = lambda: att_sp(px4, thrust=hover + 0.1)   # noqa: E731
    px4.run(0.2, stream)
    px4.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    px4.run(1.0, stream)
    assert z_up(px4) > 0.5 and abs(px4.v.physics.x[0]) < 0.01      # level climb
    px4.run(0.5, lambda: att_sp(px4, q=(1, 0, 0, 0), thrust=hover, mask=128))  # rates (0) + hover thrust
    assert abs(px4.v.physics.x[1]) < 0.05
    vz0 = px4.v.physics.x[7]
    px4.run(0.5, lambda: px4.c.mav.set_actuator_control_target_encode(0, 0, 1, 1, [0, 0, 0, hover, 0, 0, 0, 0]))
    assert px4.v.fc.setpoint.kind == "actuator" and abs(px4.v.physics.x[7] - vz0) < 0.1   # hover thrust: no accel
    px4.run(0.5, lambda: px4.c.mav.set_actuator_control_target_encode(0, 0, 1, 1, [0, 0, 0, 1.0, 0, 0, 0, 0]))
    assert px4.v.physics.x[7] - vz0 > 2.0                                                  # full thrust: climbs


def test_ardupilot_guided_takeoff_climb_rate_and_timeout(ap):
    ap.send(ap.c.mav.set_mode_encode(1, 1, 4))
    assert ap.take("COMMAND_ACK", lambda m: m.command == 11)[-1].result == 0
    assert ap.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert ap.cmd(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == 0
    ap.run(5.0)
    assert z_up(ap) == pytest.approx(5.0, abs=0.15) and ap.heartbeat().custom_mode == 4
    # thrust as climb rate (GUID_OPTIONS = 0): 0.5 holds, 1.0 climbs at WPNAV_SPEED_UP
    ap.run(1.0, lambda: att_sp(ap, thrust=0.5))
    assert z_up(ap) == pytest.approx(5.0, abs=0.2)
    ap.run(2.0, lambda: att_sp(ap, thrust=1.0))
    assert z_up(ap) > 8.0
    # partial body rates are refused
    n = ap.v.rejected_setpoints
    ap.send(att_sp(ap, mask=128 | 4))
    assert ap.v.rejected_setpoints == n + 1
    # GUID_TIMEOUT: target times out -> level, hold altitude
    ap.run(0.5, lambda: att_sp(ap, q=(math.cos(0.1), math.sin(0.1), 0, 0), thrust=0.5))
    assert ap.v.physics.x[0] == pytest.approx(0.2, abs=0.05)
    ap.run(4.0)
    assert ap.v.fc.guided_timed_out and abs(ap.v.physics.x[0]) < 0.02


def test_ardupilot_refuses_setpoints_outside_guided_and_arming_in_land(ap):
    ap.send(att_sp(ap))
    assert ap.v.fc.setpoint is None and ap.v.ignored_messages >= 1
    ap.send(ap.c.mav.set_mode_encode(1, 1, 9))                           # LAND
    assert ap.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ml.MAV_RESULT_DENIED
    assert ap.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == 0          # forced


def test_rtl_returns_home_and_lands(px4):
    px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    stream = lambda: pos_sp(px4, 4.0, -3.0, -2.0)      # noqa: E731
    px4.run(0.2, stream)
    px4.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    px4.run(5.0, stream)
    assert px4.cmd(ml.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
    px4.run(30.0)
    x = px4.v.physics.x
    assert abs(x[8]) < 0.4 and abs(x[10]) < 0.4 and x[6] == 0.0 and not px4.v.fc.armed
