"""The inner loops in the vehicle, over real UDP on 127.0.0.1: attitude steps per personality, PARAM_SET of a
gain, the hover throttle reported, default stream rates in vehicle time, --inner-loop paper (the twin)."""
import math

import pytest

from quadlink.link import MavConnection, mavlink as ml
from vehicle_harness import Harness

from sim_vehicle.inner import hover_for
from sim_vehicle.vehicle import Config, Vehicle

pytestmark = pytest.mark.process   # real UDP sockets on 127.0.0.1

PX4_OFFBOARD = 6                 # PX4 custom main mode
AP_GUIDED = 4                    # ArduCopter custom mode


def _param(h, name):
    h.send(h.c.mav.param_request_read_encode(1, 1, name.encode(), -1))
    got = h.take("PARAM_VALUE", lambda m: m.param_id == name)
    return got[-1].param_value


def _set(h, name, value, ptype=ml.MAV_PARAM_TYPE_REAL32):
    h.send(h.c.mav.param_set_encode(1, 1, name.encode(), value, ptype))
    return h.take("PARAM_VALUE", lambda m: m.param_id == name)[-1].param_value


def _att(h, roll_ned, thrust):
    q = (math.cos(roll_ned / 2), math.sin(roll_ned / 2), 0.0, 0.0)
    return h.c.mav.set_attitude_target_encode(0, 1, 1, 0b111, q, 0, 0, 0, thrust)   # body rates ignored


def _roll_step(autopilot, params=()):
    """Take off on attitude setpoints, hover, then a 10 deg roll step: (vehicle times [s], roll [rad]) after it."""
    h = Harness(autopilot)
    try:
        if autopilot == "ardupilot":
            assert _set(h, "GUID_OPTIONS", 8, ml.MAV_PARAM_TYPE_INT32) == 8
            h.cmd(ml.MAV_CMD_SET_MESSAGE_INTERVAL, ml.MAVLINK_MSG_ID_ATTITUDE, 10_000)    # SR1_EXTRA1 is 1 Hz
            h.cmd(ml.MAV_CMD_SET_MESSAGE_INTERVAL, ml.MAVLINK_MSG_ID_ATTITUDE_TARGET, 100_000)
        for name, value in params:
            assert _set(h, name, value) == pytest.approx(value)
        hover = _param(h, "MPC_THR_HOVER" if autopilot == "px4" else "MOT_THST_HOVER")
        climb = lambda: _att(h, 0.0, hover + 0.1)                # noqa: E731
        h.run(0.3, climb)
        h.cmd(ml.MAV_CMD_DO_SET_MODE, 1, PX4_OFFBOARD if autopilot == "px4" else AP_GUIDED, 0)
        assert h.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ml.MAV_RESULT_ACCEPTED
        h.run(1.5, climb)
        h.run(1.0, lambda: _att(h, 0.0, hover))
        assert h.v.physics.x[6] > 0.5 and h.v.physics.inner.active      # flying, on the inner loop
        t0 = h.v.t_us / 1e6
        h.take("ATTITUDE")
        h.take("ATTITUDE_TARGET")
        h.run(2.0, lambda: _att(h, math.radians(10.0), hover))
        att = h.take("ATTITUDE")
        target = h.take("ATTITUDE_TARGET")[-1]            # what the inner loop tracks: the setpoint sent
        assert target.type_mask == 0 and target.thrust == pytest.approx(hover, abs=1e-6)
        assert 2 * math.atan2(target.q[1], target.q[0]) == pytest.approx(math.radians(10.0), abs=1e-5)
        return [m.time_boot_ms / 1e3 - t0 for m in att], [m.roll for m in att]
    finally:
        h.close()


def _first(ts, rs, level):
    return next(t for t, r in zip(ts, rs) if r >= level)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_attitude_step_over_udp_and_a_gain_changes_it(autopilot):
    step = math.radians(10.0)
    ts, rs = _roll_step(autopilot)
    assert _first(ts, rs, 0.9 * step) < 0.45 and max(rs) < 1.08 * step and rs[-1] == pytest.approx(step, abs=0.01)
    slow_gain = ("MC_ROLL_P", 3.0) if autopilot == "px4" else ("ATC_INPUT_TC", 0.5)
    ts2, rs2 = _roll_step(autopilot, [slow_gain])
    assert _first(ts2, rs2, 0.9 * step) > 1.5 * _first(ts, rs, 0.9 * step)


def test_param_set_validates_inner_gains():
    h = Harness("px4")
    try:
        assert _set(h, "MC_ROLL_P", 20.0) == pytest.approx(6.5)            # out of range [0, 12]: refused
        assert _set(h, "MC_ROLL_P", 7.0) == pytest.approx(7.0) and h.v.physics.inner.ctl.att.kp[0] == 7.0
        assert _set(h, "MC_YAWRATE_P", 0.6) == pytest.approx(0.6)         # the bound itself, as a float32
        assert _param(h, "THR_MDL_FAC") == pytest.approx(0.5)              # the OS4 airframe value
        assert _param(h, "MPC_THR_HOVER") == pytest.approx(h.v.params.airframe.hover_throttle, rel=1e-6)
        _set(h, "THR_MDL_FAC", 0.0)                                        # thrust model no longer matches
        assert _param(h, "MPC_THR_HOVER") > h.v.params.airframe.hover_throttle + 0.05
    finally:
        h.close()
    h = Harness("ardupilot")
    try:
        assert _param(h, "MOT_THST_HOVER") == pytest.approx(
            hover_for("ardupilot", h.v.params.airframe, h.v.params.inner_getter()), rel=1e-6)
        assert _set(h, "ATC_RATE_FF_ENAB", 0, ml.MAV_PARAM_TYPE_INT32) == 0 and not h.v.physics.inner.ctl.ff_enabled
        assert _set(h, "MOT_SPIN_MAX", 0.5) == pytest.approx(0.95)         # out of range [0.9, 1]: refused
    finally:
        h.close()


def test_ardupilot_armed_idle_is_mot_spin_arm():
    h = Harness("ardupilot")
    try:
        h.cmd(ml.MAV_CMD_DO_SET_MODE, 1, AP_GUIDED, 0)
        h.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        h.run(0.2)
        w = h.v.physics.w
        assert w == pytest.approx([h.v.physics.inner.motors.steady_speed(0.10)] * 4)
        assert _set(h, "MOT_SPIN_ARM", 0.2) == pytest.approx(0.2)
        h.run(0.2)
        assert h.v.physics.w[0] == pytest.approx(h.v.physics.inner.motors.steady_speed(0.2), rel=1e-6)
    finally:
        h.close()


def test_inner_loop_paper_is_the_twin():
    v = Vehicle(Config(outs=("udpin:127.0.0.1:0",), quiet=True, inner_loop="paper"))
    try:
        assert v.physics.inner is None and not v.physics.own_inner_loop
        assert v.params["thr_hover"] == pytest.approx(v.params.airframe.hover_throttle)
    finally:
        v.close()


def _rates(v, conns, seconds):
    """Run the vehicle `seconds` of vehicle time; per client, {message: rate in vehicle time [Hz]}."""
    got = [[] for _ in conns]
    n = int(round(seconds * 1e6 / v.period_us))
    for i in range(n):
        v.advance_period()
        v.send_due()
        if i % 10 == 0:
            v.poll_links(0.0)
            for k, c in enumerate(conns):
                got[k] += c.poll(0.0)
    for k, c in enumerate(conns):
        got[k] += c.poll(0.05)
    out = []
    for msgs in got:               # stamped messages: rate from their vehicle-time stamps, others: count / time
        stamps, counts = {}, {}
        for m in msgs:
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
            t = getattr(m, "time_boot_ms", None)
            if t is not None:
                stamps.setdefault(m.get_type(), []).append(t / 1e3)
        rate = {k: n / seconds for k, n in counts.items()}
        rate.update({k: (len(ts) - 1) / (ts[-1] - ts[0]) for k, ts in stamps.items() if len(ts) > 2 and ts[-1] > ts[0]})
        out.append(rate)
    return out


def test_default_stream_rates_per_personality_and_link():
    v = Vehicle(Config(outs=("udpin:127.0.0.1:0", "udpin:127.0.0.1:0"), quiet=True))
    conns = [MavConnection(f"udpout:127.0.0.1:{ln.local_address[1]}", 255, 190) for ln in v.links]
    try:
        for c in conns:
            c.send(c.mav.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        onboard, normal = _rates(v, conns, 4.0)
        # PX4 mavlink_main.cpp: MAVLINK_MODE_ONBOARD on the offboard link, MAVLINK_MODE_NORMAL on the GCS link
        for name, hz in (("ATTITUDE", 100), ("LOCAL_POSITION_NED", 30), ("ATTITUDE_QUATERNION", 50),
                         ("HIGHRES_IMU", 50), ("GLOBAL_POSITION_INT", 50), ("SYS_STATUS", 5), ("ATTITUDE_TARGET", 10)):
            assert onboard[name] == pytest.approx(hz, rel=0.05), name
        assert normal["ATTITUDE"] == pytest.approx(15, rel=0.05) and normal["GLOBAL_POSITION_INT"] == pytest.approx(5)
        assert normal["ATTITUDE_TARGET"] == pytest.approx(2, rel=0.05)
        assert "ODOMETRY" not in normal and "ACTUATOR_OUTPUT_STATUS" not in onboard
    finally:
        for c in conns:
            c.close()
        v.close()
    v = Vehicle(Config(autopilot="ardupilot", outs=("udpin:127.0.0.1:0",), quiet=True))
    c = MavConnection(f"udpout:127.0.0.1:{v.links[0].local_address[1]}", 255, 190)
    try:
        c.send(c.mav.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        (low,) = _rates(v, [c], 5.0)
        assert low["ATTITUDE"] == pytest.approx(1.0, rel=0.05) and low["GLOBAL_POSITION_INT"] == pytest.approx(1.0)
        c.send(c.mav.request_data_stream_encode(1, 1, ml.MAV_DATA_STREAM_EXTRA1, 50, 1))
        c.send(c.mav.command_long_encode(1, 1, ml.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                         ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20_000, 0, 0, 0, 0, 0))
        v.poll_links(0.05)
        (asked,) = _rates(v, [c], 2.0)
        assert asked["ATTITUDE"] == pytest.approx(50, rel=0.05) and asked["LOCAL_POSITION_NED"] == pytest.approx(50, rel=0.05)
        c.send(c.mav.command_long_encode(1, 1, ml.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                         ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 0, 0, 0, 0, 0, 0))   # 0: default
        v.poll_links(0.05)
        (back,) = _rates(v, [c], 5.0)
        assert back["LOCAL_POSITION_NED"] == pytest.approx(1.0, rel=0.05)
    finally:
        c.close()
        v.close()
