"""sim_vehicle in-process over real UDP on 127.0.0.1: the test drives simulated time itself (fast, deterministic).
Identity, commands, parameters, missions, bad input, telemetry frames, physics options and signing; the flight modes
and failsafes are tests/test_vehicle_flight.py. Harness: tests/vehicle_harness.py.
"""
import math
import struct

import pytest

from quadlink.link import mavlink as ml
from sim_vehicle.vehicle import Config, Vehicle
from vehicle_harness import NAN, Harness, ap, att_sp, pos_sp, px4, z_up  # noqa: F401 (fixtures px4, ap)


# ---------------------------------------------------------------- identity
def test_heartbeat_identity_px4_and_ardupilot(px4, ap):
    px4.run(1.1)
    hb = px4.take("HEARTBEAT")[-1]
    assert (hb.type, hb.autopilot, hb.get_srcComponent()) == (ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_PX4, 1)
    assert hb.custom_mode == (4 << 16) | (3 << 24)            # AUTO.LOITER (hold)
    assert hb.base_mode & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & 128
    assert hb.system_status == ml.MAV_STATE_STANDBY
    ap.run(1.1)
    hb = ap.take("HEARTBEAT")[-1]
    assert hb.autopilot == ml.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0       # STABILIZE


def test_autopilot_version_and_request_message(px4):
    assert px4.cmd(ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION, NAN, NAN, NAN, NAN, NAN, NAN) == 0
    av = px4.take("AUTOPILOT_VERSION")[-1]
    assert av.capabilities & ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert av.capabilities & ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2 and not av.capabilities & ml.MAV_PROTOCOL_CAPABILITY_FTP
    assert av.flight_sw_version >> 24 == 1
    assert px4.cmd(ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_HOME_POSITION) == 0
    assert px4.take("HOME_POSITION")
    assert px4.cmd(ml.MAV_CMD_REQUEST_MESSAGE, 99999) == ml.MAV_RESULT_DENIED


def test_commands_acked_unknown_and_foreign(px4):
    assert px4.cmd(31337) == ml.MAV_RESULT_UNSUPPORTED
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=7) is None     # another system: not acted on
    assert not px4.v.fc.armed and px4.v.ignored_messages >= 1
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1, NAN, NAN, NAN, NAN, NAN, NAN) == 0
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0                # retry: idempotent
    assert px4.v.fc.armed
    hb = px4.take("HEARTBEAT")[-1]                                         # sent at once, right after the ACK
    assert hb.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == ml.MAV_STATE_ACTIVE


def test_message_interval(px4):
    assert px4.cmd(ml.MAV_CMD_SET_MESSAGE_INTERVAL, ml.MAVLINK_MSG_ID_ATTITUDE, 100_000) == 0
    px4.take("ATTITUDE")
    px4.run(1.0)
    n = len(px4.take("ATTITUDE"))
    assert 9 <= n <= 11
    assert px4.cmd(ml.MAV_CMD_SET_MESSAGE_INTERVAL, ml.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
    px4.run(0.5)
    assert px4.take("ATTITUDE") == []
    assert px4.cmd(ml.MAV_CMD_GET_MESSAGE_INTERVAL, ml.MAVLINK_MSG_ID_ATTITUDE) == 0
    assert px4.take("MESSAGE_INTERVAL")[-1].interval_us == -1


def test_ardupilot_request_data_stream(ap):
    ap.send(ap.c.mav.request_data_stream_encode(1, 1, ml.MAV_DATA_STREAM_ALL, 0, 0))
    ap.take("ATTITUDE")
    ap.run(0.5)
    assert ap.take("ATTITUDE") == []
    ap.send(ap.c.mav.request_data_stream_encode(1, 1, ml.MAV_DATA_STREAM_EXTRA1, 4, 1))
    ap.run(1.0)
    assert 3 <= len(ap.take("ATTITUDE")) <= 5


# ---------------------------------------------------------------- parameters
def test_param_encodings_px4_bytewise_ap_ccast(px4, ap):
    px4.send(px4.c.mav.param_request_read_encode(1, 1, b"COM_OBL_RC_ACT", -1))
    pv = px4.take("PARAM_VALUE")[-1]
    assert pv.param_type == ml.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 0
    px4.send(px4.c.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", struct.unpack("<f", struct.pack("<i", 4))[0],
                                        ml.MAV_PARAM_TYPE_INT32))
    assert px4.v.params["obl_act"] == 4
    ap.send(ap.c.mav.param_set_encode(1, 1, b"GUID_OPTIONS", 8.0, ml.MAV_PARAM_TYPE_INT32))
    pv = ap.take("PARAM_VALUE")[-1]
    assert pv.param_value == 8.0 and ap.v.params["guid_options"] == 8
    ap.send(ap.c.mav.param_set_encode(1, 1, b"RTL_ALT", 2000.0, ml.MAV_PARAM_TYPE_REAL32))   # cm on ArduPilot
    assert ap.v.params["rtl_alt"] == pytest.approx(20.0)


def test_param_list_complete_and_refusals(px4):
    px4.send(px4.c.mav.param_request_list_encode(1, 1))
    px4.pump(0.05)
    pvs = px4.take("PARAM_VALUE")
    count = pvs[0].param_count
    assert count == len(pvs) >= 40 and sorted(p.param_index for p in pvs) == list(range(count))
    names = {p.param_id for p in pvs}
    assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MPC_THR_HOVER", "COM_DISARM_PRFLT", "SIM_MASS", "SMC_ALPHA_Z"} <= names
    hover = next(p for p in pvs if p.param_id == "MPC_THR_HOVER").param_value
    assert hover == pytest.approx(px4.v.params.airframe.hover_throttle, rel=1e-6)
    for name, val in ((b"MPC_THR_HOVER", 0.3), (b"COM_OF_LOSS_T", 100.0), (b"SIM_MASS", -1.0)):
        before = px4.v.params.wire(px4.v.params.by_name[name.decode()])[0]
        px4.send(px4.c.mav.param_set_encode(1, 1, name, val, ml.MAV_PARAM_TYPE_REAL32))
        echo = px4.take("PARAM_VALUE")[-1]
        assert echo.param_id == name.decode() and echo.param_value == pytest.approx(before)
    assert px4.take("STATUSTEXT")


def test_refusal_statustexts_are_budgeted_across_kinds(px4):
    """PARAM_SETs with ever-new unknown names are each refused (PARAM_VALUE echo or silence), but the STATUSTEXTs
    they cause are capped per second in all, so a hostile sender cannot flood the ground-station link."""
    from sim_vehicle.vehicle import REFUSAL_TEXTS_PER_S
    px4.take("STATUSTEXT")
    for i in range(40):
        px4.c.send(px4.c.mav.param_set_encode(1, 1, f"NOPE_{chr(65 + i % 26)}{chr(65 + i // 26)}".encode(), 1.0,
                                              ml.MAV_PARAM_TYPE_REAL32))
    px4.pump(0.05)
    texts = px4.take("STATUSTEXT")
    assert 1 <= len(texts) <= min(2 * REFUSAL_TEXTS_PER_S, 20)   # (the 40 sends may straddle a second boundary)
    assert all(t.text.startswith("Param not set") for t in texts)


def test_param_set_changes_behaviour_takeoff_alt_and_mass(px4):
    px4.send(px4.c.mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 4.0, ml.MAV_PARAM_TYPE_REAL32))
    px4.send(px4.c.mav.param_set_encode(1, 1, b"SIM_MASS", 0.8, ml.MAV_PARAM_TYPE_REAL32))
    hover = px4.take("PARAM_VALUE")
    assert px4.v.physics.c.mass_kg == pytest.approx(0.8)
    assert px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert px4.cmd(ml.MAV_CMD_NAV_TAKEOFF, NAN, 0, 0, NAN, NAN, NAN, NAN) == 0
    px4.run(6.0)
    assert z_up(px4) == pytest.approx(4.0, abs=0.2) and hover


# ---------------------------------------------------------------- mission, timesync, bad input
def test_mission_lists_start_empty_uploads_start_and_timesync(px4):
    for mt in (0, 1, 2):
        px4.send(px4.c.mav.mission_request_list_encode(1, 1, mt))
        mc = px4.take("MISSION_COUNT")[-1]
        assert mc.count == 0 and mc.mission_type == mt
    # an upload is started by requesting item 0 (the whole exchange: tests/test_missions.py)
    px4.send(px4.c.mav.mission_count_encode(1, 1, 3, 0))
    req = px4.take("MISSION_REQUEST_INT")[-1]
    assert req.seq == 0 and req.mission_type == 0
    px4.send(px4.c.mav.mission_clear_all_encode(1, 1, 0))
    assert px4.take("MISSION_ACK")[-1].type == ml.MAV_MISSION_ACCEPTED
    px4.run(0.5)
    px4.send(px4.c.mav.timesync_encode(0, 123456))
    ts = px4.take("TIMESYNC")[-1]
    assert ts.ts1 == 123456 and ts.tc1 == px4.v.t_us * 1000


def test_garbage_and_nan_commands_do_not_crash(px4):
    import random
    import socket
    rng = random.Random(3)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = px4.v.links[0].local_address
    for i in range(500):
        raw.sendto(bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 200))), addr)
    for cmd in (400, 176, 22, 511, 512, 510, 20, 21):
        px4.c.send(px4.c.mav.command_long_encode(1, 1, cmd, 0, *([NAN] * 7)))
    px4.c.send(px4.c.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", NAN, ml.MAV_PARAM_TYPE_REAL32))
    raw.close()
    for _ in range(20):
        px4.pump(0.01)
    assert px4.v.handler_errors == 0 and px4.v.links[0].stats.rx_bad > 100
    assert len(px4.take("COMMAND_ACK")) == 8 and px4.v.params["of_loss_t"] == 1.0


# ---------------------------------------------------------------- telemetry frames, physics options, signing
def test_telemetry_in_ned_frd(px4):
    stream = lambda: pos_sp(px4, 3.0, -2.0, -4.0, yaw=math.pi / 2)     # noqa: E731  (NED, yaw east)
    # PX4's onboard link does not stream ACTUATOR_OUTPUT_STATUS by default (sim_vehicle/streams.py): ask for it
    px4.cmd(ml.MAV_CMD_SET_MESSAGE_INTERVAL, ml.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, 100_000)
    px4.run(0.2, stream)
    px4.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    px4.run(8.0, stream)
    lp = px4.take("LOCAL_POSITION_NED")[-1]
    assert (lp.x, lp.y, lp.z) == pytest.approx((3.0, -2.0, -4.0), abs=0.1)
    att = px4.take("ATTITUDE")[-1]
    assert att.yaw == pytest.approx(math.pi / 2, abs=0.03)
    q = px4.take("ATTITUDE_QUATERNION")[-1]
    assert (q.q1, q.q4) == pytest.approx((math.cos(math.pi / 4), math.sin(math.pi / 4)), abs=0.02)
    g = px4.take("GLOBAL_POSITION_INT")[-1]
    assert g.relative_alt == pytest.approx(4000, abs=100) and g.lat > 473977420 and g.hdg == pytest.approx(9000, abs=200)
    imu = px4.take("HIGHRES_IMU")[-25:]          # the sign() SMC chatters: average the specific force
    assert sum(m.zacc for m in imu) / len(imu) == pytest.approx(-9.81, abs=0.3)
    assert abs(sum(m.xacc for m in imu) / len(imu)) < 0.3
    od = px4.take("ODOMETRY")[-1]
    assert (od.x, od.y, od.z) == pytest.approx((3.0, -2.0, -4.0), abs=0.1)
    acts = px4.take("ACTUATOR_OUTPUT_STATUS")[-10:]
    mean = [sum(a.actuator[i] for a in acts) / len(acts) for i in range(4)]
    assert acts[-1].active == 4 and all(abs(w - px4.v.params.airframe.omega_hover_rad_s) < 15 for w in mean)


def test_lockstep_frame_payloads_are_the_frame_messages_bytes(px4, ap):
    """Telemetry.frame_payloads (the lockstep frame built and packed in one call) gives the packets of the three
    frame messages' builders through their codecs (MavConnection.send_args), on random states, rotor speeds and
    times (zeros too: MAVLink 2 cuts trailing zero bytes), and with --latency-ms / --noise estimates."""
    import random
    from quadlink.link.codecs import CODEC_BY_CLASS, pack_payloads
    from sim_vehicle.telemetry import FRAME
    rng = random.Random(4)
    lagged = Vehicle(Config(outs=("udpin:127.0.0.1:0",), quiet=True, latency_ms=8.0,
                            noise_sigmas=(0.1, 0.1, 0.01, 0.01)))
    try:
        for v in (px4.v, ap.v, lagged):
            for k in range(200):
                ph = v.physics
                if k % 7:
                    ph.x = [rng.uniform(-50, 50) for _ in range(12)]
                    ph.w = [rng.uniform(0, 900) for _ in range(4)]
                else:
                    ph.x, ph.w = [0.0] * 12, [0.0] * 4
                if k % 3 == 0:
                    v.advance_period()
                v.t_us = rng.choice((0, rng.randint(0, 2**40), v.t_us + 4000))
                seq = rng.randint(0, 255)
                got = pack_payloads(v.telemetry.frame_payloads(), seq, 1, 1)
                want = []
                for i, name in enumerate(FRAME):
                    cls, args = v.telemetry.fields(name)
                    want.append(CODEC_BY_CLASS[cls].pack_args(args, (seq + i) % 256, 1, 1))
                assert got == want, (v.cfg.autopilot, k)
    finally:
        lagged.close()


def test_wind_and_noise_params(px4):
    for name, val in ((b"SIM_DRAG", 0.3), (b"SIM_WIND_N", 5.0), (b"SIM_NOISE", 1.0)):
        px4.send(px4.c.mav.param_set_encode(1, 1, name, val, ml.MAV_PARAM_TYPE_REAL32))
    px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    px4.cmd(ml.MAV_CMD_NAV_TAKEOFF, NAN, 0, 0, NAN, NAN, NAN, NAN)
    px4.run(8.0)
    x = px4.v.physics.x
    # holding against a north wind: tilted into it (paper theta < 0 = nose up = thrust toward -x); the SMC has
    # no integral action, so it settles downwind of the target (north, x > 0) with a bounded offset
    assert x[2] < -0.02 and 0.0 < x[8] < 3.0
    att = px4.take("ATTITUDE")[-10:]
    assert len({round(a.roll, 6) for a in att}) > 5       # noisy measurements


def test_signing_unsigned_arm_refused_signed_accepted():
    key = bytes(range(1, 33))
    h = Harness("px4", signing_key=key, signing_link_id=3)
    try:
        assert h.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) is None           # unsigned: dropped, not acted on
        assert not h.v.fc.armed and h.v.links[0].stats.rx_sig_rejected >= 1
        h.c.setup_signing(bytes(32), 1)                                     # wrong key
        assert h.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) is None and not h.v.fc.armed
        h.c.setup_signing(key, 1)
        h.send(h.c.mav.heartbeat_encode(6, 8, 0, 0, 0))                     # become a peer with a signed packet
        assert h.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0 and h.v.fc.armed
        h.run(0.1)
        assert all(m._signed for m in h.got if m.get_type() == "ATTITUDE")
    finally:
        h.close()


def test_do_reposition_command_int_both(px4, ap):
    for h, mode_cmd in ((px4, None), (ap, 4)):
        if mode_cmd:
            h.send(h.c.mav.set_mode_encode(1, 1, mode_cmd))
        assert h.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert h.cmd(ml.MAV_CMD_DO_REPOSITION) == ml.MAV_RESULT_DENIED           # landed
        h.cmd(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, h.v.home[2] + 3 if h is px4 else 3.0)
        h.run(3.0)
        lat0, lon0, _ = h.v.home
        lat = int((lat0 + math.degrees(-4.0 / 6_378_137.0)) * 1e7)               # 4 m south
        h.send(h.c.mav.command_int_encode(1, 1, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, ml.MAV_CMD_DO_REPOSITION,
                                          0, 0, -1, 1, 0, NAN, lat, int(lon0 * 1e7), 5.0))
        assert h.take("COMMAND_ACK", lambda m: m.command == ml.MAV_CMD_DO_REPOSITION)[-1].result == 0
        h.run(8.0)
        x = h.v.physics.x
        assert (x[8], x[10], x[6]) == pytest.approx((-4.0, 0.0, 5.0), abs=0.15)


def test_ardupilot_guided_nogps_and_thrust_mode(ap):
    ap.send(ap.c.mav.set_mode_encode(1, 1, 20))                         # GUIDED_NOGPS
    assert ap.heartbeat().custom_mode == 20
    n = ap.v.rejected_setpoints
    ap.send(pos_sp(ap, 0, 0, -3))
    assert ap.v.rejected_setpoints == n + 1                              # position targets refused there
    ap.send(ap.c.mav.param_set_encode(1, 1, b"GUID_OPTIONS", 8.0, ml.MAV_PARAM_TYPE_INT32))
    hover = ap.v.params.airframe.hover_throttle
    assert ap.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    ap.run(1.0, lambda: att_sp(ap, thrust=hover + 0.15))                 # thrust as thrust: accelerates up
    vz1 = ap.v.physics.x[7]
    ap.run(0.5, lambda: att_sp(ap, thrust=hover + 0.15))
    assert ap.v.physics.x[7] > vz1 + 0.5 > 0.5
    b = ap.take("BATTERY_STATUS")[-1]
    assert b.current_consumed > 0 and b.current_battery > 100 and b.voltages[0] < 4200


def test_servo_and_status_while_flying(px4):
    px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    px4.cmd(ml.MAV_CMD_NAV_TAKEOFF)
    px4.run(3.0)
    so = px4.take("SERVO_OUTPUT_RAW")[-1]
    assert all(1500 < v < 1900 for v in (so.servo1_raw, so.servo2_raw, so.servo3_raw, so.servo4_raw))
    ss = px4.take("SYS_STATUS")[-1]
    assert ss.onboard_control_sensors_health & ml.MAV_SYS_STATUS_PREARM_CHECK and ss.battery_remaining < 100
    vfr = px4.take("VFR_HUD")[-1]
    assert 40 < vfr.throttle < 60 and vfr.alt == pytest.approx(px4.v.home[2] + 2.5, abs=0.3)


def test_state_outside_the_model_crashes_cleanly(px4):
    """Guard against a state that leaves the model's domain (e.g. a tumbling vehicle): crash, reset, no NaN."""
    px4.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    px4.cmd(ml.MAV_CMD_NAV_TAKEOFF)
    px4.run(2.0)
    px4.v.physics.x[1] = 5e3                          # roll rate far beyond anything physical
    px4.v.physics.x[0] = 7.0                          # and an unwrapped angle
    px4.run(0.5)
    x = px4.v.physics.x
    assert px4.v.crashes == 1 and not px4.v.fc.armed and all(math.isfinite(v) for v in x) and x[6] == 0.0
    assert any("Crash" in m.text for m in px4.take("STATUSTEXT"))


def test_physics_wraps_euler_angles_in_the_air():
    from quadlink.core.params import load_airframe
    from sim_vehicle.physics import Physics
    af = load_airframe()
    ph = Physics(af)
    ph.x[6], ph.x[0], ph.x[4] = 10.0, 7.0, -4.0
    ph.set_rotor_command([af.omega_hover_rad_s] * 4)
    ph.step()
    assert ph.x[0] == pytest.approx(7.0 - 2 * math.pi, abs=1e-3) and ph.x[4] == pytest.approx(2 * math.pi - 4.0, abs=1e-3)
    assert not ph.crashed and not ph.on_ground


def test_motor_lag_and_seeded_gusts():
    import dataclasses
    from quadlink.core.params import load_airframe
    from sim_vehicle.physics import Physics
    af = dataclasses.replace(load_airframe(), motor_tau_s=0.05, linear_drag_N_s_m=0.3)
    ph = Physics(af)
    ph.set_rotor_command([300.0] * 4)
    for _ in range(50):                                     # one time constant
        ph.step()
    assert ph.w[0] == pytest.approx(300.0 * (1 - math.exp(-1.0)), rel=0.01)
    runs = []
    for seed in (1, 1, 2):
        ph = Physics(af, seed=seed)
        ph.gust_std = 3.0
        ph.x[6] = 10.0
        ph.w = [af.omega_hover_rad_s] * 4
        ph.set_rotor_command([af.omega_hover_rad_s] * 4)
        for _ in range(2000):
            ph.step()
        runs.append((ph.x[8], ph.x[10], ph.x[6]))
    assert runs[0] == runs[1] and runs[0] != runs[2]        # seeded: reproducible, seed matters
    assert math.hypot(runs[0][0], runs[0][1]) > 0.05        # gusts push the vehicle through the drag
