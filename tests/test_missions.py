"""The mission protocol between quadlink's client and sim_vehicle's server, real processes over real UDP:
upload, download and clear of mission, fence and rally lists; ArduPilot's home at item 0; rejected items leave
the stored list unchanged; out-of-sequence items are requested again; a second uploader is denied."""
from __future__ import annotations

import pytest

from conftest import PYTHON, free_udp_port
from quadlink.link import MavConnection, mavlink as ml
from quadlink.offboard.mission import MissionError, UploadItem, download, upload

NAV_WP, LAND, TAKEOFF = ml.MAV_CMD_NAV_WAYPOINT, ml.MAV_CMD_NAV_LAND, ml.MAV_CMD_NAV_TAKEOFF


@pytest.fixture(params=["px4", "ardupilot"])
def vehicle(request, proc):
    port = free_udp_port()
    conn = MavConnection(f"udpin:127.0.0.1:{port}", 245, 190)
    proc([PYTHON, "-m", "sim_vehicle", "--autopilot", request.param, "--quiet", "--out", f"udpout:127.0.0.1:{port}"])
    hb = conn.wait_message("HEARTBEAT", 20.0, lambda m: m.get_srcComponent() == 1)
    assert hb is not None, "no heartbeat from sim_vehicle"
    try:
        yield request.param, conn, hb.get_srcSystem()
    finally:
        conn.close()


def _items(n0=47.3977420, e0=8.5455940):
    return [UploadItem(TAKEOFF, int(n0 * 1e7), int(e0 * 1e7), 5.0),
            UploadItem(NAV_WP, int((n0 + 1e-4) * 1e7), int(e0 * 1e7), 6.0, param1=1.5, param4=90.0),
            UploadItem(NAV_WP, int((n0 + 1e-4) * 1e7), int((e0 + 1e-4) * 1e7), 7.0),
            UploadItem(LAND, 0, 0, 0.0)]


def _key(items):
    """Items as comparable tuples (NaN params, which mean 'default', compare equal to each other)."""
    return [tuple(None if isinstance(v, float) and v != v else v for v in (i.seq, i.frame, i.command, i.param1,
                                                                          i.param4, i.x, i.y, i.z)) for i in items]


def test_upload_then_download_round_trips_every_field(vehicle):
    name, conn, sysid = vehicle
    items = _items()
    upload(conn, items, sysid)
    got = download(conn, sysid)
    if name == "ardupilot":                  # ArduPilot: item 0 is home, the uploaded item 0 is overwritten
        assert got[0].command == NAV_WP and got[0].frame == ml.MAV_FRAME_GLOBAL
        got, items = got[1:], items[1:]
    assert [g.command for g in got] == [i.command for i in items]
    assert [(g.x, g.y, g.z) for g in got] == [(i.x, i.y, i.z) for i in items]
    assert got[1 if name == "px4" else 0].param1 == 1.5
    # clearing leaves nothing (ArduPilot: just home)
    upload(conn, [], sysid)
    assert len(download(conn, sysid)) == (1 if name == "ardupilot" else 0)


def test_fence_and_rally_are_stored_apart_from_the_mission(vehicle):
    _, conn, sysid = vehicle
    vtx = ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    fence = [UploadItem(vtx, int(47.39 * 1e7), int(8.54 * 1e7), 0.0, frame=ml.MAV_FRAME_GLOBAL_INT, param1=3)
             for _ in range(3)]
    rally = [UploadItem(ml.MAV_CMD_NAV_RALLY_POINT, int(47.39 * 1e7), int(8.55 * 1e7), 20.0)]
    upload(conn, fence, sysid, mission_type=ml.MAV_MISSION_TYPE_FENCE)
    upload(conn, rally, sysid, mission_type=ml.MAV_MISSION_TYPE_RALLY)
    assert [i.command for i in download(conn, sysid, mission_type=ml.MAV_MISSION_TYPE_FENCE)] == [vtx] * 3
    assert [i.command for i in download(conn, sysid, mission_type=ml.MAV_MISSION_TYPE_RALLY)] == \
        [ml.MAV_CMD_NAV_RALLY_POINT]
    # a waypoint is not a fence item: refused, and the stored fence is unchanged
    with pytest.raises(MissionError, match="MAV_MISSION_UNSUPPORTED"):
        upload(conn, _items()[:1], sysid, mission_type=ml.MAV_MISSION_TYPE_FENCE)
    assert len(download(conn, sysid, mission_type=ml.MAV_MISSION_TYPE_FENCE)) == 3
    conn.send(ml.MAVLink_mission_clear_all_message(sysid, 1, ml.MAV_MISSION_TYPE_ALL))
    ack = conn.wait_message("MISSION_ACK", 5.0)
    assert ack is not None and ack.type == ml.MAV_MISSION_ACCEPTED
    assert download(conn, sysid, mission_type=ml.MAV_MISSION_TYPE_RALLY) == []


def test_bad_item_ends_the_upload_and_keeps_the_stored_mission(vehicle):
    name, conn, sysid = vehicle
    upload(conn, _items(), sysid)
    before = download(conn, sysid)
    bad = _items()
    bad[2] = UploadItem(NAV_WP, int(95.0 * 1e7), 0, 5.0)            # latitude 95 deg
    with pytest.raises(MissionError, match="MAV_MISSION_INVALID_PARAM5_X"):
        upload(conn, bad, sysid)
    assert _key(download(conn, sysid)) == _key(before)
    with pytest.raises(MissionError, match="MAV_MISSION_UNSUPPORTED_FRAME"):
        upload(conn, [UploadItem(NAV_WP, 0, 0, 5.0, frame=99)], sysid)


def test_out_of_sequence_item_is_requested_again_and_a_second_uploader_is_denied(vehicle):
    _, conn, sysid = vehicle
    host, port = conn.peers[0][:2]              # the vehicle's own socket, as a second GCS would reach it
    other = MavConnection(f"udpout:{host}:{port}", 246, 190)
    try:
        conn.send(ml.MAVLink_mission_count_message(sysid, 1, 2, 0))
        r = conn.wait_message("MISSION_REQUEST_INT", 5.0)
        assert r is not None and r.seq == 0
        it = _items()[1]
        conn.send(ml.MAVLink_mission_item_int_message(sysid, 1, 1, it.frame, it.command, 0, 1, 0, 0, 0, 0,
                                                      it.x, it.y, it.z, 0))          # seq 1 before seq 0
        r = conn.wait_message("MISSION_REQUEST_INT", 5.0)
        assert r is not None and r.seq == 0
        # meanwhile another GCS (its own system id) tries to upload: denied, ours goes on
        other.send(ml.MAVLink_mission_count_message(sysid, 1, 1, 0))
        ack = conn.wait_message("MISSION_ACK", 5.0, lambda m: m.target_system == 246)
        assert ack is not None and ack.type == ml.MAV_MISSION_DENIED
    finally:
        other.close()
