"""The heading turn's limits come from the vehicle flown, not only from quadlink's airframe (yaw.authority_rad_s2,
yaw.vehicle_thrust_to_weight; issue 14 on vehicles that are not the airframe).

Physics: the yaw authority 4 d w_max^2 / Izz = (d / b) T_max / Izz scales with the thrust-to-weight for vehicles with
the airframe's d / b and m / Izz, so the estimate equals the true authority of such a vehicle whatever its rotors'
top; the airframe's own vehicle (a thrust curve at its thrust-to-weight) keeps its turn. One lockstep flight over UDP
(vehicle time) on the RotorPy hummingbird (thrust-to-weight 10.2, flown on the OS4's airframe, 2.0): its rates
output on NED (3, -2, -4) @ -135 deg overshot y by 7.9 % (y 2.78 x offline) when the heading turned at 8 % of the
OS4's authority (a 2.2 s turn, the whole step).
"""
from __future__ import annotations

import dataclasses
import math

import pytest

from quadlink.core.params import load_airframe
from quadlink.offboard import yaw


def _true_authority(af) -> float:
    return 4.0 * af.drag_coeff_N_m_s2 * af.omega_max_rad_s ** 2 / af.izz_kg_m2


@pytest.mark.parametrize("omega_scale", [1.0, 1.3, 2.0, 3.0])
@pytest.mark.parametrize("size", [0.5, 1.0, 1.5])
def test_estimate_is_exact_for_a_vehicle_with_the_airframes_proportions(omega_scale, size):
    """A vehicle with the OS4's d / b and m / Izz (mass and inertia scaled together by `size`) and other rotors'
    top speed: its thrust-to-weight is the OS4's x omega_scale^2 / size, and the authority estimated from the OS4 and
    that thrust-to-weight is its own 4 d w_max^2 / Izz."""
    os4 = load_airframe()
    veh = dataclasses.replace(os4, mass_kg=os4.mass_kg * size, ixx_kg_m2=os4.ixx_kg_m2 * size,
                              iyy_kg_m2=os4.iyy_kg_m2 * size, izz_kg_m2=os4.izz_kg_m2 * size,
                              omega_max_rad_s=os4.omega_max_rad_s * omega_scale)
    tw = veh.thrust_max_N / veh.weight_N
    ratio = tw / (os4.thrust_max_N / os4.weight_N)
    lo, hi = yaw.THRUST_TO_WEIGHT_RATIO
    want = _true_authority(veh) if lo <= ratio <= hi else _true_authority(os4) * min(hi, max(lo, ratio))
    assert yaw.authority_rad_s2(os4, tw) == pytest.approx(want, rel=1e-9)
    rate, acc, src = yaw.limits(os4, {}, thrust_to_weight=tw)
    assert acc == pytest.approx(max(yaw.ACCEL_MIN_RAD_S2, yaw.YAW_TORQUE_SHARE * want))
    assert "thrust-to-weight" in src["accel"]


def test_the_airframes_own_vehicle_keeps_its_turn():
    os4 = load_airframe()
    own = os4.thrust_max_N / os4.weight_N
    for tw in (own, own * 1.04, own * 0.96):           # a hover point reported to a few digits
        assert yaw.vehicle_thrust_to_weight(os4, tw * os4.weight_N) is None
    assert yaw.limits(os4, {}, thrust_to_weight=None)[1] == yaw.limits(os4, {})[1]
    assert yaw.authority_rad_s2(os4) == pytest.approx(_true_authority(os4))
    heavy = yaw.vehicle_thrust_to_weight(os4, 1.54 * os4.weight_N)   # the OS4's rotors under 0.85 kg
    assert heavy == pytest.approx(1.54)
    assert yaw.limits(os4, {}, thrust_to_weight=heavy)[1] < yaw.limits(os4, {})[1]


@pytest.mark.parametrize("bad", [0.0, -3.0, math.nan, math.inf, 1e9, 1e-9])
def test_odd_thrust_to_weight_is_bounded_or_ignored(bad):
    os4 = load_airframe()
    base = _true_authority(os4)
    a = yaw.authority_rad_s2(os4, bad)
    lo, hi = yaw.THRUST_TO_WEIGHT_RATIO
    assert math.isfinite(a) and lo * base - 1e-9 <= a <= hi * base + 1e-9
    tw = yaw.vehicle_thrust_to_weight(os4, bad * os4.weight_N) if math.isfinite(bad) else None
    assert tw is None or (math.isfinite(tw) and tw > 0.0)


@pytest.mark.slow          # a RotorPy flight (~1 min of CPU): `make check` skips it, `make test` runs it
def test_rotorpy_hummingbird_rates_turn_within_the_rotorpy_criterion(tmp_path):
    """`sim-vehicle --physics rotorpy` (hummingbird, RotorPy's shipped gains), lockstep, --output rates, NED (3, -2, -4)
    @ -135 deg: overshoot <= 5 % and settling <= 2 x the vehicle's own offline on every moving axis. Before (the
    heading turned at the OS4's 1.9 rad/s^2): y overshoot 7.9 %, y 2.78 x."""
    pytest.importorskip("rotorpy", reason="RotorPy not installed: pip install 'quadlink[rotorpy]' (in the test extra)")
    from testkit import flightmatrix as fm
    # RotorPy stepped once per control period (--rotorpy-hz 250): the same figures as at its 1 kHz to 0.01 x (y 7.90 /
    # 7.88 % before), a quarter of the CPU; a generous wall timeout for a loaded machine
    case = fm.Case("px4", "rates", "3,-2,-4@-135", vehicle_args=("--physics", "rotorpy", "--rotorpy-hz", "250"),
                   fly_args=("--no-plots",))
    o = fm.judge(fm.run_case(case, tmp_path / "flight", timeout_s=600.0), max_settling_ratio=2.0)
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    link = o.metrics["link"]
    assert link["control_clock"] == "frames" and link["inner_response"]["kind"] == "rotorpy"
    os4 = load_airframe()
    assert link["yaw_limits"]["accel_rad_s2"] > 4.0 * yaw.limits(os4, {})[1]    # the hummingbird's, not the OS4's
