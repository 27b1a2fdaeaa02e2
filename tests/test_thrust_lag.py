"""The z loop within what the vehicle's motors allow (vehiclefit.thrust_lag_s, vehiclefit.z_switch_for_lag).

Physics: inside the boundary layer the z sliding variable obeys s' = -K s (K = k_switch_z / boundary_layer +
k_linear_z); through a first-order thrust lag tau it is a second-order loop with damping 1 / (2 sqrt(K tau)).
Simulated here through the lag: robust_inner's K on RotorPy's crazyflie motors (72 ms) rings (> 50 % overshoot of s),
the bounded k_switch_z keeps it under the 30.5 % of a damping of 0.35; the OS4's own motors leave it as it is.
"""
from __future__ import annotations

import math

import pytest

from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard import vehiclefit


def _gains():
    return load_gains("robust_inner")


def _s_overshoot(k_sw: float, k_lin: float, bl: float, tau: float, dt: float = 1e-4, t_end: float = 3.0) -> float:
    """Overshoot of s from s0 = 0.5 bl (inside the boundary layer) to 0: a_cmd = -(k_sw sat(s / bl) + k_lin s),
    the vehicle's acceleration follows it through the lag tau, s' = a."""
    s, a, lo = 0.5 * bl, 0.0, 0.0
    for _ in range(int(t_end / dt)):
        u = max(-1.0, min(1.0, s / bl))
        a_cmd = -(k_sw * u + k_lin * s)
        a += (a_cmd - a) * dt / tau
        s += a * dt
        lo = min(lo, s)
    return -lo / (0.5 * bl)


def test_the_bound_keeps_the_z_loop_damped_through_slow_motors():
    g = _gains()
    tau = 0.072                                          # RotorPy crazyflie tau_m
    before = _s_overshoot(g.k_switch_z_m_s2, g.k_linear_z_1_s, g.boundary_layer, tau)
    ksw = vehiclefit.z_switch_for_lag(g, tau)
    assert ksw is not None and ksw < g.k_switch_z_m_s2
    after = _s_overshoot(ksw, g.k_linear_z_1_s, g.boundary_layer, tau)
    zeta = 0.5 / math.sqrt(vehiclefit.Z_SLOPE_LAG_MAX)
    assert before > 0.5
    assert after <= math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta)) + 0.01
    # exactly at the bound: K tau = Z_SLOPE_LAG_MAX
    assert (ksw / g.boundary_layer + g.k_linear_z_1_s) * tau == pytest.approx(vehiclefit.Z_SLOPE_LAG_MAX)


@pytest.mark.parametrize("tau", [0.0, 0.005, 0.01, 0.02])
def test_fast_motors_leave_the_gains_as_they_are(tau):
    """The OS4 (ideal motors, sim_vehicle's 20 ms plant motors behind an inner loop), RotorPy's hummingbird (5 ms)."""
    assert vehiclefit.z_switch_for_lag(_gains(), tau) is None


def test_sign_switching_has_no_slope_to_bound():
    g = _gains().replace(function="sign")
    assert vehiclefit.z_switch_for_lag(g, 0.072) is None


def test_the_lag_comes_from_what_the_vehicle_reports():
    af = load_airframe()
    assert vehiclefit.thrust_lag_s({"SIM_MOT_TAU": 0.072, "SIM_MOT_TC": 0.02}, af) == (0.072, "SIM_MOT_TAU")
    assert vehiclefit.thrust_lag_s({"SIM_MOT_TAU": 0.0, "SIM_MOT_TC": 0.02}, af) == (0.02, "SIM_MOT_TC")
    assert vehiclefit.thrust_lag_s({"SIH_T_TAU": 0.05}, af) == (0.05, "SIH_T_TAU")
    assert vehiclefit.thrust_lag_s({}, af) == (af.motor_tau_s, "airframe")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -0.1, 1e30, "x", None])
def test_odd_reported_lags_fall_back_to_the_airframe(bad):
    af = load_airframe()
    assert vehiclefit.thrust_lag_s({"SIM_MOT_TAU": bad}, af) == (af.motor_tau_s, "airframe")
    assert vehiclefit.z_switch_for_lag(_gains(), bad) is None
