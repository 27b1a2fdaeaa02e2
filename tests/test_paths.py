"""quadlink.paths: waypoint CSV and QGroundControl plan parsing, geodesy, and the analytic trajectories
(their velocity and acceleration are the exact derivatives of their position; they start and end at rest)."""
from __future__ import annotations

import json
import math

import pytest

from quadlink.paths import (Circle, Figure8, PathError, geodetic_from_ned, load_plan, load_waypoints_csv,
                            ned_from_geodetic, parse_trajectory)
from quadlink.paths.waypoints import MissionItem, waypoints_from_mission


def test_csv_with_optional_columns(tmp_path):
    f = tmp_path / "w.csv"
    f.write_text("north_m,east_m,down_m,yaw_deg,hold_s\n# a comment\n1,2,-3,90,1.5\n0,0,-3,,0\n")
    w = load_waypoints_csv(f)
    assert [x.ned_m for x in w] == [(1.0, 2.0, -3.0), (0.0, 0.0, -3.0)]
    assert w[0].yaw_deg == 90.0 and w[0].hold_s == 1.5 and w[1].yaw_deg is None


@pytest.mark.parametrize("text,needle", [
    ("x,y,z\n1,2,3\n", "header must be"),
    ("north_m,east_m,down_m\n1,2\n", ":2: 2 values for 3 columns"),
    ("north_m,east_m,down_m\n1,nan,3\n", "east_m must be finite"),
    ("north_m,east_m,down_m\n1,abc,3\n", "east_m must be a number, got 'abc'"),
    ("north_m,east_m,down_m,hold_s\n1,2,3,-1\n", "hold_s must be >= 0"),
    ("north_m,east_m,down_m\n", "no waypoints"),
])
def test_csv_errors_are_one_line_naming_the_value(tmp_path, text, needle):
    f = tmp_path / "w.csv"
    f.write_text(text)
    with pytest.raises(PathError) as e:
        load_waypoints_csv(f)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_geodesy_round_trip_and_scale():
    lat0, lon0, alt0 = 47.397742, 8.545594, 488.0
    n, e, d = ned_from_geodetic(*geodetic_from_ned(120.0, -45.0, -30.0, lat0, lon0, alt0), lat0, lon0, alt0)
    assert (n, e, d) == pytest.approx((120.0, -45.0, -30.0), abs=1e-6)
    # one arc-minute of latitude is one nautical mile (to the sphere's accuracy: 0.2 %)
    n1, _, _ = ned_from_geodetic(lat0 + 1 / 60, lon0, alt0, lat0, lon0, alt0)
    assert n1 == pytest.approx(1852.0, rel=3e-3)


def _plan(items, home=(47.0, 8.0, 500.0)):
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"plannedHomePosition": list(home), "items": items, "version": 2}}


def _simple(cmd, lat, lon, alt, p1=0, p4=None, frame=3):
    return {"type": "SimpleItem", "command": cmd, "frame": frame, "autoContinue": True,
            "params": [p1, 0, 0, p4, lat, lon, alt]}


def test_plan_becomes_ned_relative_to_home(tmp_path):
    lat0, lon0 = 47.0, 8.0
    lat1, lon1, _ = geodetic_from_ned(10.0, 5.0, 0.0, lat0, lon0, 500.0)
    f = tmp_path / "p.plan"
    f.write_text(json.dumps(_plan([_simple(22, 0, 0, 4), _simple(16, lat1, lon1, 6, p1=2.0, p4=90),
                                   _simple(21, 0, 0, 0)])))
    w = load_plan(f)
    assert w[0].ned_m == pytest.approx((0.0, 0.0, -4.0))
    assert w[1].ned_m == pytest.approx((10.0, 5.0, -6.0), abs=1e-6) and w[1].hold_s == 2.0 and w[1].yaw_deg == 90
    assert w[2].land and w[2].ned_m[:2] == pytest.approx((10.0, 5.0), abs=1e-6)


def test_plan_with_a_survey_is_refused_by_name(tmp_path):
    f = tmp_path / "p.plan"
    f.write_text(json.dumps(_plan([{"type": "ComplexItem", "complexItemType": "survey"}])))
    with pytest.raises(PathError, match="'survey'"):
        load_plan(f)
    f.write_text(json.dumps({"fileType": "Nope"}))
    with pytest.raises(PathError, match="not a QGroundControl plan"):
        load_plan(f)


def test_mission_items_with_unflyable_commands_are_listed():
    items = [MissionItem(0, 6, 16, 0, 0, 47e7, 8e7, 5), MissionItem(1, 6, 201, 0, 0, 0, 0, 0)]
    with pytest.raises(PathError, match="#1 command 201"):
        waypoints_from_mission(items, (47.0, 8.0, 500.0))


def _numeric_derivative(f, t, h=1e-5):
    a, b = f(t + h), f(t - h)
    return tuple((x - y) / (2 * h) for x, y in zip(a, b))


@pytest.mark.parametrize("traj", [Circle(2.0, 8.0), Circle(1.0, 5.0, laps=2.5, ramp_s=1.0, down_m=-1.0),
                                  Figure8(3.0, 10.0), Figure8(1.5, 6.0, laps=1.0, ramp_s=6.0)])
def test_velocity_and_acceleration_are_the_exact_derivatives(traj):
    for k in range(1, 200):
        t = traj.duration_s * k / 200 + 1e-3
        s = traj.sample(t)
        v = _numeric_derivative(lambda u: traj.sample(u).pos_ned_m, t)
        a = _numeric_derivative(lambda u: traj.sample(u).vel_ned_m_s, t)
        assert v == pytest.approx(s.vel_ned_m_s, abs=1e-6)
        assert a == pytest.approx(s.acc_ned_m_s2, abs=1e-5)


def test_circle_geometry_starts_and_ends_at_rest_at_the_start():
    c = Circle(2.0, 8.0, laps=1.0)
    for t in (0.0, c.duration_s, c.duration_s + 5.0):
        s = c.sample(t)
        assert s.pos_ned_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
        assert s.vel_ned_m_s == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    # every point is on the circle of radius 2 centred 2 m south, and at cruise the speed is 2 pi r / T
    for k in range(50):
        n, e, _ = c.sample(c.duration_s * k / 50).pos_ned_m
        assert math.hypot(n + 2.0, e) == pytest.approx(2.0, abs=1e-9)
    cruise = c.sample(c.phase.ramp_s + 0.5)
    assert math.hypot(*cruise.vel_ned_m_s[:2]) == pytest.approx(2 * math.pi * 2.0 / 8.0, rel=1e-9)
    # centripetal acceleration at cruise: v^2 / r, pointing at the centre
    a = cruise.acc_ned_m_s2
    n, e, _ = cruise.pos_ned_m
    assert math.hypot(a[0], a[1]) == pytest.approx((2 * math.pi * 2.0 / 8.0) ** 2 / 2.0, rel=1e-9)
    assert (a[0] * (-2.0 - n) + a[1] * (-e)) > 0


@pytest.mark.parametrize("spec,needle", [
    ("spiral:radius=1", "kind must be one of"), ("circle:radius=2", "missing period="),
    ("circle:radius=-2,period=3", "radius must be a finite number > 0"),
    ("circle:radius=2,period=nan", "period must be finite"), ("circle:size=2,period=3", "unknown parameter"),
    ("figure8:size=2,period=4,ramp=9", "ramp must be"),
])
def test_trajectory_spec_errors(spec, needle):
    with pytest.raises(PathError, match=needle):
        parse_trajectory(spec)


def test_parse_trajectory_values():
    t = parse_trajectory("figure8:size=3,period=12,laps=2,down=-2,yaw=45")
    assert isinstance(t, Figure8) and t.size_m == 3 and t.phase.laps == 2 and t.down_m == -2
    assert t.yaw_rad == pytest.approx(math.pi / 4) and t.duration_s == pytest.approx(2 * 12 + 3)
