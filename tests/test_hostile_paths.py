"""Malformed input files -- paths, airframe/gains TOML, signing timestamps (found by trying, session 6): each is a
one-line error naming the file, the item and the value, never a TypeError traceback and never a flight to a point
that is not on Earth."""
import json

import pytest

from quadlink.paths import PathError, load_plan, load_waypoints_csv


def _plan(items, home=(47.0, 8.0, 500.0)):
    return {"fileType": "Plan", "version": 1, "mission": {"plannedHomePosition": list(home), "items": items}}


def _wp(params, frame=3, cmd=16):
    return {"type": "SimpleItem", "command": cmd, "frame": frame, "params": params}


OK = [0, 0, 0, None, 47.00001, 8.00001, 5]


@pytest.mark.parametrize("doc,needle", [
    # before: TypeError tracebacks (exit 1) from int()/float() of a list
    (_plan([_wp(OK, frame=[3])]), "mission item 1: frame must be an integer, got [3]"),
    (_plan([_wp(OK[:6] + [[5]])]), "mission item 1: params[6] must be a finite number or null, got [5]"),
    # before: 'could not convert string to float' naming neither file nor item
    (_plan([_wp(OK[:6] + ["abc"])]), "mission item 1: params[6] must be a finite number or null, got 'abc'"),
    # before: silently truncated / converted
    (_plan([_wp(OK, frame=3.7)]), "frame must be an integer, got 3.7"),
    (_plan([_wp([True] + OK[1:])]), "params[0] must be a finite number or null, got True"),
    # before: accepted (a 'waypoint' 5,000 km or 1e293 m away; only the geofence after the heartbeat stopped it)
    (_plan([_wp(OK[:4] + [95.0, 8.0, 5])]), "latitude/longitude 95.0, 8.0 outside"),
    (_plan([_wp(OK[:4] + [1e300, 8.0, 5])]), "outside [-90, 90] x [-180, 180]"),
    (_plan([_wp(OK)], home=(float("nan"), 8.0, 500.0)), "plannedHomePosition"),
    (_plan([_wp(OK)], home=(47.0, 200.0, 500.0)), "plannedHomePosition"),
])
def test_bad_plan_is_one_line_naming_the_value(tmp_path, doc, needle):
    f = tmp_path / "m.plan"
    f.write_text(json.dumps(doc))
    with pytest.raises(PathError) as e:
        load_plan(f)
    assert needle in str(e.value) and str(f) in str(e.value) and "\n" not in str(e.value)


def test_integral_float_frame_and_null_params_still_load(tmp_path):
    f = tmp_path / "m.plan"
    f.write_text(json.dumps(_plan([_wp(OK, frame=3.0), _wp([None] * 7, frame=3, cmd=21)])))
    w = load_plan(f)
    assert len(w) == 2 and w[1].land


@pytest.mark.parametrize("loader,name", [(load_plan, "m.plan"), (load_waypoints_csv, "w.csv")])
def test_binary_file_names_the_file(tmp_path, loader, name):
    f = tmp_path / name
    f.write_bytes(b"\xff\xfe\x00\x81north_m")
    with pytest.raises(PathError) as e:       # before: "'utf-8' codec can't decode byte 0xff" naming no file
        loader(f)
    assert str(f) in str(e.value) and "UTF-8" in str(e.value)


@pytest.mark.parametrize("spec,needle", [
    # before: all accepted; laps/period 1e300 then hung in the geofence's 0.1 s sampling after the heartbeat
    ("circle:radius=2,period=8,laps=1e300", "lasts 8e+300 s"),
    ("circle:radius=2,period=1e300", "at most 3600 s"),
    ("circle:radius=2,period=1e-300", "peak speed"),
    ("circle:radius=2,period=0.01", "peak speed 1.26e+03 m/s"),
    ("figure8:size=2,period=8,ramp=1e-300", "peak acceleration"),
    ("circle:radius=1e300,period=8", "within 10000 m"),
    ("circle:radius=2,period=8,down=-1e300", "within 10000 m"),
])
def test_trajectory_that_cannot_be_flown_is_refused_by_name(spec, needle):
    from quadlink.paths import parse_trajectory
    with pytest.raises(PathError) as e:
        parse_trajectory(spec)
    assert needle in str(e.value) and spec in str(e.value) and "\n" not in str(e.value)


def test_trajectory_without_cruise_samples_its_midpoint():
    # ramp = laps x period leaves no cruise: before, sample(ramp) recursed forever (RecursionError), and the
    # geofence check samples exactly there (duration x 80/160), so `fly --trajectory circle:radius=2,period=8,
    # ramp=8` crashed after the heartbeat
    from quadlink.paths import parse_trajectory
    tr = parse_trajectory("circle:radius=2,period=8,ramp=8")
    mid = tr.sample(8.0)
    assert mid.pos_ned_m[0] == pytest.approx(-4.0) and mid.vel_ned_m_s[1] == pytest.approx(2 * 3.141592653589793 / 4)
    assert tr.sample(tr.duration_s).pos_ned_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("loader", ["load_airframe", "load_gains"])
def test_binary_airframe_or_gains_file_names_the_file(tmp_path, loader):
    from quadlink.core import params
    f = tmp_path / "x.toml"
    f.write_bytes(b"\xee\x00\x81mass_kg = 1")
    with pytest.raises(params.ParamError) as e:     # before: "'utf-8' codec can't decode byte 0xee" naming no file
        getattr(params, loader)(str(f))
    assert str(f) in str(e.value) and "UTF-8" in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("content", [bytes(range(128, 200)), "²".encode(), "١٢٣".encode()])
def test_signing_timestamp_file_with_junk_names_the_file(tmp_path, content):
    from quadlink.link import LinkError
    from quadlink.link.signing import SigningState
    f = tmp_path / "ts"
    f.write_bytes(content)
    # before: a UnicodeDecodeError / int() ValueError ("invalid literal for int()") naming no file
    with pytest.raises(LinkError) as e:
        SigningState(bytes(32), timestamp_file=str(f))
    assert str(f) in str(e.value) and "one decimal number" in str(e.value)
