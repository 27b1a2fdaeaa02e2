"""Finite but absurd airframe / gains values (1e308, 1e-300, negative inertia, motor_tau 1e6 s) are refused in one
line naming the field, its value and the bound (quadlink/core/params.py RANGE_NOTE), while every real multirotor
from a 30 g Crazyflie to a 25 kg octocopter, the bundled files and RotorPy's vehicles load. Before (session 6):
accepted, and `quadlink simulate` then failed with "bang-bang accelerations must be finite", naming no field."""
from __future__ import annotations

import dataclasses
import subprocess

import pytest

from conftest import PYTHON
from quadlink.core.params import (BUNDLED_GAINS, Airframe, Gains, ParamError, load_airframe, load_gains,
                                  to_mapping)

OS4 = load_airframe()
NUMERIC_AF = [f.name for f in dataclasses.fields(Airframe) if f.metadata.get("kind", float) is float]
NUMERIC_GAINS = [f.name for f in dataclasses.fields(Gains) if f.metadata.get("kind", float) is float]

# two real ends of the range: a Crazyflie 2.1 (Bitcraze / RotorPy's crazyflie_params) and a 25 kg heavy-lift
# octocopter's equivalent quadrotor model (two coaxial motors per arm; 30-inch propellers at ~400 rad/s)
CRAZYFLIE = dict(mass_kg=0.03, arm_length_m=0.046, ixx_kg_m2=1.43e-5, iyy_kg_m2=1.43e-5, izz_kg_m2=2.89e-5,
                 rotor_inertia_kg_m2=3e-9, thrust_coeff_N_s2=2.3e-8, drag_coeff_N_m_s2=7.8e-10, gravity_m_s2=9.81,
                 omega_max_rad_s=2500.0, motor_tau_s=0.072, linear_drag_N_s_m=0.0)
OCTO_25KG = dict(mass_kg=25.0, arm_length_m=0.7, ixx_kg_m2=1.5, iyy_kg_m2=1.5, izz_kg_m2=2.8,
                 rotor_inertia_kg_m2=2e-3, thrust_coeff_N_s2=9e-4, drag_coeff_N_m_s2=2.5e-5, gravity_m_s2=9.81,
                 omega_max_rad_s=420.0, motor_tau_s=0.12, linear_drag_N_s_m=2.0)


@pytest.mark.parametrize("values", [CRAZYFLIE, OCTO_25KG], ids=["crazyflie", "octo25kg"])
def test_real_multirotors_at_both_ends_load(values):
    af = Airframe(**values)
    assert 1.2 < af.thrust_to_weight < 10


def test_rotorpy_vehicles_load():
    rp = pytest.importorskip("sim_vehicle.physics_rotorpy")
    pytest.importorskip("rotorpy")
    import importlib
    for name in ("crazyflie", "crazyfliebrushless", "hummingbird", "px4_sihsim_quadx"):
        qp = importlib.import_module(f"rotorpy.vehicles.{name}_params").quad_params
        assert rp.airframe_from_rotorpy(name, qp).mass_kg == qp["mass"]


def test_bundled_gains_load():
    for name in BUNDLED_GAINS:
        assert isinstance(load_gains(name), Gains)


def _refusal(cls, base, name, value) -> str:
    with pytest.raises(ParamError) as e:
        cls(**{**base, name: value})
    msg = str(e.value)
    assert "\n" not in msg and name in msg, msg
    return msg


@pytest.mark.parametrize("name", NUMERIC_AF)
def test_every_airframe_field_refuses_1e308(name):
    msg = _refusal(Airframe, to_mapping(OS4)["airframe"], name, 1e308)
    # the field's own bound, or (omega_max, thrust_coeff) the thrust-to-weight it makes
    assert "1e+308" in msg and ("<=" in msg or "]" in msg), msg


@pytest.mark.parametrize("name", [n for n in NUMERIC_AF if dataclasses.fields(Airframe)[NUMERIC_AF.index(n)]
                                  .metadata.get("lo") is not None])
def test_every_positive_airframe_field_refuses_1e_300(name):
    msg = _refusal(Airframe, to_mapping(OS4)["airframe"], name, 1e-300)
    assert "1e-300" in msg or "hover rotor speed" in msg, msg


@pytest.mark.parametrize("name,value,bound", [
    ("ixx_kg_m2", -7.5e-3, "> 0"), ("rotor_inertia_kg_m2", -1e-5, ">= 0"), ("motor_tau_s", 1e6, "<= 1"),
    ("thrust_coeff_N_s2", 1e308, "in [1e-10, 0.1]"), ("mass_kg", 1e-300, "[0.005, 250]"), ("gravity_m_s2", 1e3, "[1, 30]"),
])
def test_absurd_airframe_values_name_field_value_and_bound(name, value, bound):
    msg = _refusal(Airframe, to_mapping(OS4)["airframe"], name, value)
    assert repr(value) in msg and bound in msg, msg


@pytest.mark.parametrize("name", NUMERIC_GAINS)
def test_every_gains_field_refuses_1e308(name):
    base = {k: v for sec in to_mapping(load_gains("robust")).values() for k, v in sec.items()}
    msg = _refusal(Gains, base, name, 1e308)
    assert "1e+308" in msg, msg


@pytest.mark.parametrize("name", ["boundary_layer", "attitude_filter_wn_rad_s", "attitude_filter_zeta",
                                  "speed_max_xy_m_s", "accel_max_z_m_s2", "alpha_xy_1_s", "ceiling_recovery_1_s"])
def test_gains_that_divide_refuse_1e_300(name):
    base = {k: v for sec in to_mapping(load_gains("robust")).values() for k, v in sec.items()}
    assert "1e-300" in _refusal(Gains, base, name, 1e-300)


@pytest.mark.process
@pytest.mark.parametrize("line,field", [("thrust_coeff_N_s2 = 3.13e-5", "thrust_coeff_N_s2 = 1e308"),
                                        ("motor_tau_s = 0.0", "motor_tau_s = 1e6"),
                                        ("ixx_kg_m2 = 7.5e-3", "ixx_kg_m2 = 1e-300")])
def test_simulate_with_an_absurd_airframe_is_one_line_naming_the_field(tmp_path, line, field):
    from importlib import resources
    text = resources.files("quadlink").joinpath("airframes", "os4.toml").read_text()
    assert line in text
    p = tmp_path / "absurd.toml"
    p.write_text(text.replace(line, field, 1))
    r = subprocess.run([PYTHON, "-m", "quadlink", "simulate", "--airframe", str(p), "--duration", "2",
                        "--out", str(tmp_path / "o"), "--no-plots"], capture_output=True, text=True, timeout=120)
    err = r.stderr.strip()
    # before: exit 1 after the run set up, "bang-bang accelerations must be finite" (1e308), or a run that
    # integrated a 1e6 s motor lag / a 1e-300 inertia to nonsense; now exit 2 at once
    assert r.returncode == 2 and "\n" not in err and field.split(" =")[0] in err and "absurd.toml" in err, (r, err)
    assert "bang-bang" not in err


@pytest.mark.parametrize("line,new,words", [
    # before: OverflowError traceback from float() of a 400-digit TOML integer
    ("mass_kg = 0.65", "mass_kg = " + "9" * 400, ("mass_kg", "400 digits")),
    # before: accepted; the name is printed in every report line: ESC [ 2 J cleared the terminal
    ('name = "OS4"', 'name = "\\u001b[2JOS4"', ("name", "printable", "x1b")),
    ('name = "OS4"', 'name = "' + "x" * 100 + '"', ("name", "64 printable")),
    # an integer for a string field is named as the integer the file has, not as a float
    ('name = "OS4"', "name = 4", ("name", "got 4")),
])
def test_airframe_file_values_outside_the_arithmetic_are_one_line(tmp_path, line, new, words):
    from importlib import resources
    text = resources.files("quadlink").joinpath("airframes", "os4.toml").read_text()
    assert line in text
    p = tmp_path / "x.toml"
    p.write_text(text.replace(line, new, 1))
    with pytest.raises(ParamError) as e:
        load_airframe(p)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words) and "got 4.0" not in msg, msg


def test_a_huge_parameter_file_is_one_line(tmp_path):
    import os
    p = tmp_path / "huge.toml"
    p.write_text("[airframe]\n")
    os.truncate(p, 2 * 1024 * 1024)                    # before: read and parsed whole (a 1 GB file: 1 GB of memory)
    with pytest.raises(ParamError) as e:
        load_airframe(p)
    assert "\n" not in str(e.value) and "1,048,576" in str(e.value)
