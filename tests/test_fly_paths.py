"""Paths and missions flown by `quadlink fly` over real UDP against a lockstep sim-vehicle (issue 13 item 1):
a waypoint file, a QGroundControl plan, a mission uploaded to the vehicle then downloaded with `--mission
vehicle`, a circle (tracking RMS error reported and bounded), and two flights in a row on one vehicle (the
second switches the vehicle out of the LAND mode the first left it in). Timing is judged in vehicle time."""
from __future__ import annotations

import json
import math
import subprocess

import pytest

from conftest import PYTHON, free_udp_port
from flyhelpers import FLY_TIMEOUT_S, vehicle_argv
from quadlink.link import MavConnection, mavlink as ml
from quadlink.offboard.mission import UploadItem, upload

pytestmark = pytest.mark.process

FAST = ("--param", "MPC_LAND_SPEED=3", "--param", "COM_DISARM_LAND=0.5")


def _fly(port, out, *args, timeout_s=FLY_TIMEOUT_S):
    argv = [PYTHON, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{port}", "--out", str(out), "--no-plots",
            "--hold", "0.5", *map(str, args)]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s)
    return r, (json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else None)


def _vehicle(proc, ports, autopilot="px4"):
    return proc(vehicle_argv(autopilot, ports, extra=FAST), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _start_then_vehicle(proc, tmp_path, port, *args):
    """quadlink fly binds its udpin port first (as in the PX4 SITL arrangement), then the vehicle starts."""
    out = tmp_path / "fly"
    argv = [PYTHON, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{port}", "--out", str(out),
            "--no-plots", "--hold", "0.5", *map(str, args)]
    fly = proc(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    _vehicle(proc, [port])
    text = fly.communicate(timeout=FLY_TIMEOUT_S)[0].decode()
    return fly.returncode, text, json.loads((out / "metrics.json").read_text())


def _check_legs(doc, expect_ned, tol_m):
    legs = doc["legs"]
    assert [leg["kind"] for leg in legs] == ["goto"] * len(expect_ned)
    for leg, ned in zip(legs, expect_ned):
        assert max(abs(a - b) for a, b in zip(leg["target_ned_m"], ned)) < tol_m, (leg, ned)
        assert leg["time_to_arrive_s"] is not None and 0 < leg["time_to_arrive_s"] < 30
    # the flight ends at the last target (relative to the start, paper frame: x N, y W, z up)
    n, e, d = expect_ned[-1]
    fo = doc["final_offset"]
    assert math.dist((fo["x"], -fo["y"], -fo["z"]), (n, e, d)) < 0.15, fo


def test_waypoint_file(tmp_path, proc):
    csv = tmp_path / "square.csv"
    csv.write_text("north_m,east_m,down_m,yaw_deg,hold_s\n0,0,-2,,0.2\n2,0,-2,,0\n2,2,-2,90,0\n0,2,-2,,0.3\n")
    rc, text, doc = _start_then_vehicle(proc, tmp_path, free_udp_port(), "--waypoints", csv, "--accept-radius", 0.15)
    assert rc == 0, text
    _check_legs(doc, [(0, 0, -2), (2, 0, -2), (2, 2, -2), (0, 2, -2)], 1e-6)
    assert text.count("-> step: leg ") == 4 and "hold -> land" in text, text
    assert doc["tracking_rms_m"] is None and "x" not in doc      # no Table I for a path
    legs = doc["legs"]
    assert all(leg["overshoot_m"] >= 0 and leg["cross_track_max_m"] >= 0 for leg in legs), legs
    # the climb is straight up; the first side starts 0.2 s after arriving, nearly at rest (measured 0.066 m)
    assert legs[0]["cross_track_max_m"] < 0.05 and legs[1]["cross_track_max_m"] < 0.15, legs


def test_plan_file(tmp_path, proc):
    lat0, lon0 = 47.397742, 8.545594
    dlat = 3.0 / 6378137.0 * 180 / math.pi                     # 3 m north
    items = [{"type": "SimpleItem", "command": 22, "frame": 3, "params": [0, 0, 0, None, 0, 0, 2.5]},
             {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0.5, 0, 0, None, lat0 + dlat, lon0, 2.5]},
             {"type": "SimpleItem", "command": 21, "frame": 3, "params": [0, 0, 0, None, 0, 0, 0]}]
    plan = tmp_path / "hop.plan"
    plan.write_text(json.dumps({"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
                                "mission": {"plannedHomePosition": [lat0, lon0, 488.0], "items": items,
                                            "cruiseSpeed": 5, "hoverSpeed": 2, "version": 2}}))
    rc, text, doc = _start_then_vehicle(proc, tmp_path, free_udp_port(), "--plan", plan)
    assert rc == 0, text
    _check_legs(doc, [(0, 0, -2.5), (3.0, 0, -2.5)], 0.01)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mission_uploaded_then_flown_from_the_vehicle(tmp_path, proc, autopilot):
    gcs_port, fly_port = free_udp_port(), free_udp_port()
    gcs = MavConnection(f"udpin:127.0.0.1:{gcs_port}", 255, 190)
    try:
        extra = FAST if autopilot == "px4" else ("--param", "LAND_SPEED=300")
        proc(vehicle_argv(autopilot, [gcs_port, fly_port], extra=extra), stdout=subprocess.DEVNULL,
             stderr=subprocess.DEVNULL)
        hb = gcs.wait_message("HEARTBEAT", 20.0, lambda m: m.get_srcComponent() == 1)
        assert hb is not None
        sysid = hb.get_srcSystem()
        gcs.send(gcs.mav.command_long_encode(sysid, 1, ml.MAV_CMD_REQUEST_MESSAGE, 0, ml.MAVLINK_MSG_ID_HOME_POSITION,
                                             0, 0, 0, 0, 0, 0))
        home = gcs.wait_message("HOME_POSITION", 5.0)
        assert home is not None
        lat, lon = home.latitude, home.longitude
        d_e7 = round(2.0 / 6378137.0 * 180 / math.pi * 1e7)         # 2 m in degE7 of latitude
        items = [UploadItem(ml.MAV_CMD_NAV_TAKEOFF, lat, lon, 2.0),
                 UploadItem(ml.MAV_CMD_NAV_WAYPOINT, lat + d_e7, lon, 2.0),
                 UploadItem(ml.MAV_CMD_NAV_LAND, 0, 0, 0.0)]
        if autopilot == "ardupilot":       # ArduPilot's item 0 is home (a ground station uploads a placeholder)
            items.insert(0, UploadItem(ml.MAV_CMD_NAV_WAYPOINT, lat, lon, 0.0))
        upload(gcs, items, sysid)
    finally:
        gcs.close()
    out = tmp_path / "fly"
    args = ("--param", "GUID_OPTIONS=8") if autopilot == "ardupilot" else ()
    r, doc = _fly(fly_port, out, "--mission", "vehicle", *args)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "items downloaded" in r.stderr, r.stderr
    # TAKEOFF at home (straight up, at the start's horizontal position) then 2 m north; both 2 m up
    _check_legs(doc, [(0, 0, -2), (2, 0, -2)], 0.05)


def test_circle_tracking_rms_is_reported_and_bounded(tmp_path, proc):
    radius, period = 2.0, 8.0
    rc, text, doc = _start_then_vehicle(proc, tmp_path, free_udp_port(), "--target", 0, 0, -2,
                                        "--trajectory", f"circle:radius={radius:g},period={period:g}")
    assert rc == 0, text
    legs = doc["legs"]
    assert [leg["kind"] for leg in legs] == ["goto", "follow"]
    fol = legs[1]
    # 250 Hz over the ramped lap (period + 2 x period/4 ramps... laps x period + ramp of vehicle time)
    assert fol["duration_s"] == pytest.approx(period * 1.25, abs=1e-6)
    assert fol["samples"] >= 0.9 * 250 * fol["duration_s"]
    rms = doc["tracking_rms_m"]
    assert rms == fol["tracking_rms_m"]
    # bounded: cruise speed 2 pi R / T = 1.57 m/s behind the bundled PX4's attitude loop (~0.15 s); with the
    # acceleration fed forward early by the modelled lag measured 0.006 m (without that lead 0.075 m: this
    # bound catches it; docs/api.md)
    assert 0 < rms < 0.025 * radius, fol
    assert fol["max_error_m"] < 0.05 * radius, fol
    assert "tracking RMS" in text


def test_two_flights_in_a_row_on_one_vehicle(tmp_path, proc):
    """The first flight leaves the vehicle in AUTO.LAND on the ground; the second switches it to Hold (AUTO.LOITER)
    before arming, as MAVSDK does, instead of refusing."""
    port = free_udp_port()
    _vehicle(proc, [port])
    for k in (1, 2):
        r, doc = _fly(port, tmp_path / f"f{k}", "--target", 0, 0, -1, "--clock", "frames")
        assert r.returncode == 0, r.stdout + r.stderr
        assert doc["legs"][0]["time_to_arrive_s"] is not None
        if k == 2:
            assert "on the ground in AUTO.LAND: switching to AUTO.LOITER before arming" in r.stderr, r.stderr


@pytest.mark.realtime
def test_no_setpoints_after_land_on_a_wall_clocked_link(tmp_path):
    """ArduPilot logs every setpoint it ignores in LAND: once LAND is accepted, quadlink sends none to a vehicle
    that is not in lockstep (here the bundled ArduPilot free-running at 4x). Judged on quadlink's own .tlog:
    SET_ATTITUDE_TARGETs after the HEARTBEAT that first reports LAND."""
    from pymavlink import mavutil

    from flyhelpers import Flight
    from quadlink.autopilots import by_name
    tlog = tmp_path / "fly.tlog"
    with Flight(tmp_path, "ardupilot", "attitude", lockstep=False, vehicle_extra=("--speedup", "4"),
                fly_extra=("--param", "GUID_OPTIONS=8", "--target", "0", "0", "1", "--hold", "0.5",
                           "--log", str(tlog))) as f:
        assert f.wait() == 0, f.err.text()
    land = by_name("ardupilot").land_mode()
    m = mavutil.mavlink_connection(str(tlog))
    n_before = n_after = 0
    in_land = False
    while (msg := m.recv_match(type=["HEARTBEAT", "SET_ATTITUDE_TARGET"])) is not None:
        if msg.get_type() == "HEARTBEAT":
            if msg.get_srcComponent() == 1 and msg.custom_mode == land:
                in_land = True
        elif in_land:
            n_after += 1
        else:
            n_before += 1
    assert in_land and n_before > 100, (in_land, n_before)
    # at most the one answering the frame that arrived with the LAND acknowledgement (sent before quadlink had
    # read it); before this change every frame of the landing was answered (219 here)
    assert n_after <= 1, f"{n_after} setpoints sent while the vehicle was in LAND"
