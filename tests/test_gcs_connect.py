"""A pymavlink (mavutil) ground-station script walking QGroundControl's connect sequence against sim_vehicle
(QGC InitialConnectStateMachine, reference §4.1): heartbeat -> AUTOPILOT_VERSION -> full parameter download ->
mission/fence/rally counts -> home position. Each step must answer, for both personalities."""
import os
import time

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from conftest import PYTHON, free_udp_port  # noqa: E402
from quadlink import autopilots  # noqa: E402


def recv(conn, type_, timeout_s=10.0, cond=None):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        m = conn.recv_match(type=type_, blocking=True, timeout=0.5)
        if m is not None and (cond is None or cond(m)):
            return m
    raise AssertionError(f"no {type_} within {timeout_s} s")


@pytest.mark.realtime
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_qgc_connect_sequence(proc, autopilot):
    port = free_udp_port()
    proc([PYTHON, "-m", "sim_vehicle", "--quiet", "--autopilot", autopilot, "--out", f"udpout:127.0.0.1:{port}"])
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        hb = recv(gcs, "HEARTBEAT", 20, lambda m: m.get_srcComponent() == 1)
        assert hb.autopilot == (12 if autopilot == "px4" else 3) and hb.type == 2 and hb.get_srcSystem() == 1
        gcs.target_system, gcs.target_component = 1, 1
        gcs.mav.heartbeat_send(6, 8, 0, 0, 0)           # GCS heartbeat, as QGC does
        # 1. AUTOPILOT_VERSION via REQUEST_MESSAGE
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        ack = recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE)
        assert ack.result == 0 and ack.target_system == 255 and ack.target_component == 190
        av = recv(gcs, "AUTOPILOT_VERSION")
        bytewise = bool(av.capabilities & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        ccast = bool(av.capabilities & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        assert (bytewise, ccast) == ((True, False) if autopilot == "px4" else (False, True))
        # 2. full parameter download
        gcs.mav.param_request_list_send(1, 1)
        first = recv(gcs, "PARAM_VALUE")
        seen = {first.param_index: first.param_id}
        t0 = time.monotonic()
        while len(seen) < first.param_count and time.monotonic() - t0 < 15:
            m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if m:
                seen[m.param_index] = m.param_id
        missing = sorted(set(range(first.param_count)) - set(seen))
        for i in missing:                                # QGC re-requests missing indices one by one
            gcs.mav.param_request_read_send(1, 1, b"", i)
            m = recv(gcs, "PARAM_VALUE", cond=lambda m, i=i: m.param_index == i)
            seen[i] = m.param_id
        assert len(seen) == first.param_count >= 40
        assert ("COM_OF_LOSS_T" in seen.values()) == (autopilot == "px4")
        assert ("GUID_TIMEOUT" in seen.values()) == (autopilot == "ardupilot")
        # 3. mission, fence, rally: empty lists (ArduPilot's mission holds its home as item 0)
        for mt in (0, 1, 2):
            gcs.mav.mission_request_list_send(1, 1, mt)
            mc = recv(gcs, "MISSION_COUNT", cond=lambda m, mt=mt: m.mission_type == mt)
            assert mc.count == (1 if mt == 0 and autopilots.by_name(autopilot).mission_home_at_seq0 else 0)
        # 4. home position
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0)
        home = recv(gcs, "HOME_POSITION")
        lat, _lon, alt = autopilots.by_name(autopilot).home           # the personality's SITL default home
        assert abs(home.latitude / 1e7 - lat) < 1e-6 and home.altitude == round(alt * 1000)
        # telemetry a QGC main view needs keeps flowing
        for t in ("SYS_STATUS", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "BATTERY_STATUS", "GPS_RAW_INT"):
            recv(gcs, t, 5)
    finally:
        gcs.close()
