"""The flight matrix's yardstick for a vehicle that is not quadlink's default airframe (testkit/flightjudge.py,
docs/history/flying-real-vehicles-sessions.md 11.11): the offline flight of *that* vehicle's airframe, the default airframe's ratio
beside it."""
from __future__ import annotations

import pytest

from quadlink.core.params import load_airframe
from testkit import flightmatrix as fm
from testkit.flightcase import Outcome
from testkit.flightjudge import offline, vehicle_airframe


@pytest.mark.unit
def test_vehicle_airframe_from_the_case_arguments(tmp_path):
    assert vehicle_airframe(fm.Case("px4", "attitude", "3,-2,-4")) is None
    from importlib.resources import files
    text = files("quadlink").joinpath("airframes", "os4.toml").read_text().replace("mass_kg = 0.65 ", "mass_kg = 0.85 ")
    af_path = tmp_path / "heavy.toml"
    af_path.write_text(text)
    af = vehicle_airframe(fm.Case("px4", "attitude", "3,-2,-4", vehicle_args=("--airframe", str(af_path))))
    assert af.mass_kg == 0.85 and af.ixx_kg_m2 == load_airframe().ixx_kg_m2


@pytest.mark.unit
def test_rotorpy_vehicle_airframe_and_its_overrides():
    pytest.importorskip("rotorpy", reason="RotorPy not installed: pip install 'quadlink[rotorpy]'")
    from sim_vehicle.physics_rotorpy import airframe_from_rotorpy
    hb = vehicle_airframe(fm.Case("px4", "rates", "2,0,-2@90", vehicle_args=("--physics", "rotorpy")))
    assert hb == airframe_from_rotorpy("hummingbird")
    cf = vehicle_airframe(fm.Case("px4", "rates", "2,0,-2@90", vehicle_args=(
        "--physics", "rotorpy", "--rotorpy-vehicle", "crazyflie", "--rotorpy-param", "mass=0.04")))
    assert cf.mass_kg == 0.04 and cf.izz_kg_m2 == airframe_from_rotorpy("crazyflie").izz_kg_m2


@pytest.mark.unit
def test_judge_uses_the_vehicles_own_offline_and_reports_the_default_ratio(tmp_path):
    from importlib.resources import files
    text = files("quadlink").joinpath("airframes", "os4.toml").read_text().replace("mass_kg = 0.65 ", "mass_kg = 0.85 ")
    af_path = tmp_path / "heavy.toml"
    af_path.write_text(text)
    step = "0,0,-5"
    own, _ = offline(step, airframe=load_airframe(str(af_path)))
    default, _ = offline(step)
    assert own["z"]["settling_time_s"] != default["z"]["settling_time_s"]   # a heavier vehicle settles otherwise
    ts = 1.5 * own["z"]["settling_time_s"]                  # the flight: 1.5 x its own offline
    case = fm.Case("px4", "attitude", step, vehicle_args=("--airframe", str(af_path)))
    o = Outcome(case, 0)
    o.metrics = {a: {"overshoot_pct": 0.0, "settling_time_s": ts if a == "z" else None} for a in "xyz"}
    fm.judge(o)
    r = fm.row(o)
    assert r["z_ratio"] == pytest.approx(1.5) and r["z_ratio_default"] == pytest.approx(ts / default["z"]["settling_time_s"])
    assert o.ok == (1.5 <= 1.6)
    o2 = Outcome(fm.Case("px4", "attitude", step), 0)           # the default airframe: as before, no second ratio
    o2.metrics = o.metrics
    fm.judge(o2)
    assert fm.row(o2)["z_ratio"] == pytest.approx(ts / default["z"]["settling_time_s"])
    assert fm.row(o2)["z_ratio_default"] is None
