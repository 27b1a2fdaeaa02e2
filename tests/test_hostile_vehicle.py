"""Hostile input to sim_vehicle the fuzz and the security tests do not send (found by trying, session 6): each
case is answered with the protocol's refusal and leaves the vehicle's handlers without an error. In-process
vehicle, real UDP on 127.0.0.1 (tests/vehicle_harness.py)."""
import pytest

from quadlink.link import mavlink as ml
from vehicle_harness import NAN, ap, px4  # noqa: F401 (fixtures px4, ap)


def _upload_one(h, item):
    """MISSION_COUNT(1) then `item`; the MISSION_ACK results received."""
    h.send(h.c.mav.mission_count_encode(1, 1, 1, ml.MAV_MISSION_TYPE_MISSION))
    h.take("MISSION_REQUEST_INT")
    h.send(item)
    return [a.type for a in h.take("MISSION_ACK")]


def _local_item(h, north_m, east_m):
    """A float MISSION_ITEM in MAV_FRAME_LOCAL_NED (stored as MISSION_ITEM_INT's int32 x/y in 1e-4 m)."""
    return h.c.mav.mission_item_encode(1, 1, 0, ml.MAV_FRAME_LOCAL_NED, ml.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                       0, 0, 0, NAN, north_m, east_m, -3.0, ml.MAV_MISSION_TYPE_MISSION)


@pytest.mark.parametrize("north_m,east_m,result", [
    (1e30, 2.0, ml.MAV_MISSION_INVALID_PARAM5_X),
    (3e5, 2.0, ml.MAV_MISSION_INVALID_PARAM5_X),          # 3e9 x 1e-4 m: beyond int32
    (2.0, -3e5, ml.MAV_MISSION_INVALID_PARAM6_Y),
])
def test_local_mission_item_beyond_int32_is_refused_not_stored(px4, north_m, east_m, result):
    # before: accepted and stored; the next MISSION_REQUEST_INT (any GCS downloading) raised struct.error in
    # the handler (handler_errors 1, no answer), and so did every later download of that mission
    assert _upload_one(px4, _local_item(px4, north_m, east_m)) == [result]
    px4.send(px4.c.mav.mission_request_list_encode(1, 1, ml.MAV_MISSION_TYPE_MISSION))
    assert [m.count for m in px4.take("MISSION_COUNT")] == [0]          # the stored (empty) mission unchanged
    assert px4.v.handler_errors == 0


def test_local_mission_item_within_int32_round_trips(px4):
    assert _upload_one(px4, _local_item(px4, 2e5, -2e5)) == [ml.MAV_MISSION_ACCEPTED]
    px4.send(px4.c.mav.mission_request_int_encode(1, 1, 0, ml.MAV_MISSION_TYPE_MISSION))
    items = px4.take("MISSION_ITEM_INT")
    assert [(m.x, m.y) for m in items] == [(2_000_000_000, -2_000_000_000)]
    assert px4.v.handler_errors == 0


@pytest.mark.process
@pytest.mark.parametrize("option", ["--tlog", "--log"])
def test_sim_vehicle_output_file_in_a_missing_directory_is_one_line(tmp_path, option):
    import subprocess
    from conftest import PYTHON, free_udp_port
    r = subprocess.run([PYTHON, "-m", "sim_vehicle", "--out", f"udpout:127.0.0.1:{free_udp_port()}", option,
                        str(tmp_path / "missing" / "f")], capture_output=True, text=True, timeout=120)
    # before: a FileNotFoundError traceback (exit 1)
    err = r.stderr.strip()
    assert r.returncode == 2 and "\n" not in err and "Traceback" not in err and "missing" in err, err


@pytest.mark.parametrize("ptype", [ml.MAV_PARAM_TYPE_INT32, ml.MAV_PARAM_TYPE_UINT8, ml.MAV_PARAM_TYPE_INT16])
@pytest.mark.parametrize("value", [NAN, float("inf")])
def test_ardupilot_param_set_nan_as_an_integer_type_is_refused_with_the_unchanged_value(ap, ptype, value):
    # ArduPilot ignores param_type (C-cast floats): before, an integer type with NaN raised ValueError in the
    # PARAM_SET handler (handler_errors 1) and no PARAM_VALUE came back
    before = ap.v.params["guid_options"]
    ap.send(ap.c.mav.param_set_encode(1, 1, b"GUID_OPTIONS", value, ptype))
    echo = ap.take("PARAM_VALUE")
    assert [(m.param_id, m.param_value) for m in echo] == [("GUID_OPTIONS", float(before))]
    assert ap.v.params["guid_options"] == before and ap.v.params_refused == 1 and ap.v.handler_errors == 0


def test_param_request_list_flood_is_not_an_amplifier(px4):
    # before: every PARAM_REQUEST_LIST sent the whole table (~80 PARAM_VALUE): a real-time vehicle answered
    # 1,808 requests in 1.5 s with 138,206 datagrams. Now one list per requester and link per second (vehicle time)
    n = len(px4.v.params.defs)
    for _ in range(50):
        px4.c.send(px4.c.mav.param_request_list_encode(1, 1))
    px4.pump(0.05)
    px4.pump(0.05)
    assert len(px4.take("PARAM_VALUE")) == n
    assert px4.v.ignored_messages == 49 and px4.v.handler_errors == 0
    px4.run(1.0)                                  # a GCS retrying after a second gets the list again
    px4.send(px4.c.mav.param_request_list_encode(1, 1))
    assert len(px4.take("PARAM_VALUE")) == n


@pytest.mark.parametrize("z_m,ardupilot_result", [(1e30, ml.MAV_MISSION_INVALID_PARAM7),
                                                  (83_000.0, ml.MAV_MISSION_INVALID_PARAM7),
                                                  (82_999.0, ml.MAV_MISSION_ACCEPTED)])
def test_mission_altitude_beyond_ardupilots_location_is_refused_there(px4, ap, z_m, ardupilot_result):
    # ArduPilot's AP_Mission: |z| >= LOCATION_ALT_MAX_M (83,000 m) -> MAV_MISSION_INVALID_PARAM7 (its Location keeps
    # cm in an int32); PX4 stores the float. Before: 1e30 m was stored by the ArduPilot personality too
    def item(h):
        return h.c.mav.mission_item_int_encode(1, 1, 0, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, ml.MAV_CMD_NAV_WAYPOINT,
                                               0, 1, 0, 0, 0, NAN, 473977420, 85455940, z_m,
                                               ml.MAV_MISSION_TYPE_MISSION)
    assert _upload_one(ap, item(ap)) == [ardupilot_result]
    assert _upload_one(px4, item(px4)) == [ml.MAV_MISSION_ACCEPTED]
    assert ap.v.handler_errors == 0 and px4.v.handler_errors == 0
