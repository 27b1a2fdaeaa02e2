"""Airframe and gain files: the bundled ones load with the documented values; bad ones are rejected in one
line that names the field."""
import math
from pathlib import Path

import pytest

from quadlink.core.params import ParamError, load_airframe, load_gains, to_mapping

OS4 = Path(__file__).resolve().parents[1] / "quadlink" / "airframes" / "os4.toml"
PAPER = Path(__file__).resolve().parents[1] / "quadlink" / "gains" / "paper.toml"


def test_bundled_os4_values_and_thrust_to_weight():
    af = load_airframe()
    assert (af.mass_kg, af.arm_length_m, af.ixx_kg_m2, af.iyy_kg_m2, af.izz_kg_m2) == (0.65, 0.23, 7.5e-3, 7.5e-3, 1.3e-2)
    assert (af.rotor_inertia_kg_m2, af.thrust_coeff_N_s2, af.drag_coeff_N_m_s2) == (6e-5, 3.13e-5, 7.5e-7)
    assert af.thrust_to_weight == pytest.approx(2.0, abs=0.05)
    assert af.omega_max_rad_s > af.omega_hover_rad_s


def test_bundled_gains_are_the_papers():
    g = load_gains()
    assert g.alpha_roll_1_s == g.alpha_pitch_1_s == g.alpha_yaw_1_s == g.alpha_z_1_s == 3.0
    assert g.k_switch_roll_rad_s2 == g.k_switch_pitch_rad_s2 == g.k_switch_yaw_rad_s2 == 1.0
    assert g.k_linear_roll_1_s == g.k_linear_pitch_1_s == g.k_linear_yaw_1_s == 2.0
    assert g.function == "sign"
    # E20: V_dot < 0 needs 4 alpha k_lin > 1 on every loop
    for a, k in ((g.alpha_roll_1_s, g.k_linear_roll_1_s), (g.alpha_z_1_s, g.k_linear_z_1_s),
                 (g.alpha_xy_1_s, g.k_linear_xy_1_s)):
        assert 4 * a * k > 1


def _write(tmp_path, text, name="x.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _one_line(e):
    msg = str(e.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize("old,new,field", [
    ("mass_kg = 0.65", "mass_kg = -1.0", "mass_kg"),
    ("ixx_kg_m2 = 7.5e-3", "ixx_kg_m2 = 0", "ixx_kg_m2"),
    ("thrust_coeff_N_s2 = 3.13e-5", 'thrust_coeff_N_s2 = "big"', "thrust_coeff_N_s2"),
    ("omega_max_rad_s = 320.0", "omega_max_rad_s = 150.0", "omega_max_rad_s"),       # below hover (~226)
    ("gravity_m_s2 = 9.81", "gravity_m_s2 = nan", "gravity_m_s2"),
    ("arm_length_m = 0.23", "arm_length_m = inf", "arm_length_m"),
    ("motor_tau_s = 0.0", "motor_tau_s = -0.01", "motor_tau_s"),
    ("mass_kg = 0.65", "mass_kg = 0.65\nmass_g = 650", "mass_g"),                      # unknown field
    ("izz_kg_m2 = 1.3e-2", "", "izz_kg_m2"),                                          # missing field
])
def test_bad_airframe_file_names_the_field(tmp_path, old, new, field):
    text = OS4.read_text()
    assert old in text
    p = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ParamError) as e:
        load_airframe(p)
    msg = _one_line(e)
    assert field in msg and str(p) in msg


@pytest.mark.parametrize("old,new,field", [
    ('function = "sign"', 'function = "signum"', "function"),
    ("tilt_max_deg = 35.0", "tilt_max_deg = 90.0", "tilt_max_deg"),
    ("alpha_z_1_s = 3.0", "alpha_z_1_s = 0.0", "alpha_z_1_s"),
    ("k_linear_z_1_s = 2.0", "k_linear_z_1_s = -2.0", "k_linear_z_1_s"),
])
def test_bad_gains_file_names_the_field(tmp_path, old, new, field):
    text = PAPER.read_text()
    assert old in text
    p = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ParamError) as e:
        load_gains(p)
    assert field in _one_line(e)


def test_unreadable_and_invalid_toml(tmp_path):
    with pytest.raises(ParamError) as e:
        load_airframe(tmp_path / "nope.toml")
    assert "nope.toml" in _one_line(e)
    with pytest.raises(ParamError) as e:
        load_airframe(_write(tmp_path, "[airframe\nmass_kg = 1"))
    assert "TOML" in _one_line(e)


def test_round_trip_through_mapping():
    from quadlink.core.params import Airframe, from_mapping
    af = load_airframe()
    assert from_mapping(Airframe, to_mapping(af), "x") == af
    assert math.isfinite(af.hover_throttle) and 0 < af.hover_throttle < 1
