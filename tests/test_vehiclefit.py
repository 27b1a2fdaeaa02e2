"""The thrust curve of a vehicle that is not quadlink's airframe (quadlink/offboard/vehiclefit.py).

Physics: the bundled vehicle's own output stages and plant motors (sim_vehicle.inner.motors: PX4's THR_MDL_FAC
inversion, ArduPilot's thrust_to_actuator, the plant's (1 - k) c + k c^2) give the hover setpoint the autopilot
reports and the force at every setpoint; quadlink sees only the reported hover point and parameters. On the airframe
itself the curve is the one fitted before (thrustmap.force_curve, bit for bit); on a heavier vehicle with the same
rotors that fit is impossible (k outside [0, 1]) and far from the truth, the autopilot's motor model is close to it.
"""
from __future__ import annotations

import pytest

from quadlink.core.params import load_airframe
from quadlink.offboard import thrustmap
from quadlink.offboard.vehiclefit import fit_motor_factor, thrust_curve
from sim_vehicle.inner.motors import ap_thrust_to_actuator, hover_throttle, quadratic_thrust, quadratic_thrust_inverse

PLANT_K = 0.5                       # the bundled vehicles' motors (SIM_MOT_FAC)
AP = {"MOT_THST_EXPO": 0.65, "MOT_SPIN_MIN": 0.15, "MOT_SPIN_MAX": 0.95}


def _chain(kind: str, thr_mdl_fac: float = PLANT_K):
    if kind == "px4":
        return lambda u: quadratic_thrust_inverse(u, thr_mdl_fac)
    return lambda u: ap_thrust_to_actuator(u, AP["MOT_THST_EXPO"], AP["MOT_SPIN_MIN"], AP["MOT_SPIN_MAX"])


def _vehicle(kind: str, mass_kg: float, thr_mdl_fac: float = PLANT_K):
    """(reported hover setpoint, true force(u) in the controller's units) of the OS4's rotors under mass_kg, flown by a
    controller built on the OS4 (its U1 = its own weight at hover: force scaled by W_os4 / W_vehicle)."""
    af = load_airframe()
    frac = mass_kg * af.gravity_m_s2 / af.thrust_max_N
    chain = _chain(kind, thr_mdl_fac)
    hover = hover_throttle(chain, PLANT_K, frac)
    scale = af.weight_N / (mass_kg * af.gravity_m_s2)
    return hover, (lambda u: scale * af.thrust_max_N * quadratic_thrust(chain(u), PLANT_K))


def _values(kind: str, thr_mdl_fac: float = PLANT_K) -> dict:
    return {"THR_MDL_FAC": thr_mdl_fac} if kind == "px4" else dict(AP)


@pytest.mark.unit
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_on_the_airframe_the_curve_is_the_fitted_one(kind):
    af = load_airframe()
    hover, true_force = _vehicle(kind, af.mass_kg)
    tc = thrust_curve(kind, _values(kind), hover, af.weight_N, af.thrust_max_N)
    force, k = thrustmap.force_curve(thrustmap.chain_from_params(kind, _values(kind)), hover, af.weight_N,
                                     af.thrust_max_N)
    assert tc.source == "airframe" and tc.motor_factor == k
    for u in (0.0, 0.2, hover, 0.8, 1.0):
        assert tc.force(u) == force(u)
        assert tc.force(u) == pytest.approx(true_force(u), rel=1e-6, abs=1e-6)     # and it is the truth here


@pytest.mark.unit
@pytest.mark.parametrize("kind, tol", [("px4", 1e-6), ("ardupilot", 0.05)])
def test_a_heavier_vehicle_gets_the_autopilots_motor_model(kind, tol):
    af = load_airframe()
    hover, true_force = _vehicle(kind, 0.85)
    chain = thrustmap.chain_from_params(kind, _values(kind))
    k_fit = fit_motor_factor(chain.command(hover), af.weight_N / af.thrust_max_N)
    assert not 0.0 <= k_fit <= 1.0                  # no motor of the family: the airframe's T/W is impossible here
    old, _ = thrustmap.force_curve(chain, hover, af.weight_N, af.thrust_max_N)
    tc = thrust_curve(kind, _values(kind), hover, af.weight_N, af.thrust_max_N)
    assert tc.source == "autopilot motor model"
    assert tc.force(hover) == pytest.approx(af.weight_N, rel=1e-9)                  # the reported hover point holds
    assert tc.thrust_max_N == pytest.approx(true_force(1.0), rel=tol)             # the top the vehicle has
    assert old(1.0) > 1.1 * true_force(1.0)         # the airframe's fit promised > 10 % more (what it flew before)
    for u in (0.3, 0.6, 0.9):
        assert tc.force(u) == pytest.approx(true_force(u), rel=max(tol, 0.06))


@pytest.mark.unit
def test_px4_motor_model_is_its_thr_mdl_fac():
    """A PX4 left linear (THR_MDL_FAC 0, PX4's shipped value) on the plant's curved motors: its own model says thrust
    linear in setpoint, so the top is W / hover -- 13 % below the truth on the heavy vehicle (a conservative top, not
    an optimistic one); the fitting THR_MDL_FAC (the test above) gives the truth."""
    af = load_airframe()
    hover, true_force = _vehicle("px4", 0.85, thr_mdl_fac=0.0)
    tc = thrust_curve("px4", {"THR_MDL_FAC": 0.0}, hover, af.weight_N, af.thrust_max_N)
    assert tc.source == "autopilot motor model" and tc.motor_factor == 0.0
    assert tc.thrust_max_N == pytest.approx(af.weight_N / hover, rel=1e-9)
    assert 0.8 * true_force(1.0) < tc.thrust_max_N < true_force(1.0)


@pytest.mark.unit
def test_other_kinds_are_the_line_through_hover_and_bad_input_is_refused():
    tc = thrust_curve("rotorpy", {}, 0.25, 5.0, 12.0)
    assert tc.thrust_max_N == pytest.approx(20.0) and tc.force(0.5) == pytest.approx(10.0) and tc.force(2.0) == 20.0
    for bad in ((0.0, 5.0, 12.0), (0.5, 5.0, 4.0), (1.0, 5.0, 12.0), (0.5, -1.0, 12.0)):
        with pytest.raises(ValueError):
            thrust_curve("px4", {}, *bad)
    assert fit_motor_factor(0.0, 0.5) == float("inf") and fit_motor_factor(0.5, 0.375) == pytest.approx(0.5)
