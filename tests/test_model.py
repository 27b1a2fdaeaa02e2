"""Physics of the corrected model (eqs 15-21): equilibria, free fall, conservation laws, the corrected rows,
and the order of the RK4 integrator."""
import dataclasses
import math
import random

import numpy as np
import pytest

from quadlink.core import model
from quadlink.core.model import (PHI, P, PSI, Q, R, THETA, VX, VY, VZ, X, Y, Z, coefficients, derivative,
                            hover_state, mechanical_energy_J, rk4_step, rk4_step_reference, rk4_steps,
                            rotor_inputs)
from quadlink.core.params import load_airframe

AF = load_airframe()
C = coefficients(AF)
G = AF.gravity_m_s2
WH = AF.omega_hover_rad_s


def _d(x, w, c=C, wind=(0.0, 0.0, 0.0)):
    return derivative(0.0, x, rotor_inputs(w, c), c, wind)


def test_hover_rotor_speed_gives_zero_acceleration_and_stays_put():
    x = hover_state(z_m=5.0, x_m=1.0, y_m=-2.0, psi_rad=0.7)
    assert WH == pytest.approx(math.sqrt(AF.mass_kg * G / (4 * AF.thrust_coeff_N_s2)))
    assert max(abs(v) for v in _d(x, [WH] * 4)) < 1e-12
    x1 = rk4_steps(0.0, x, [WH] * 4, C, 1e-3, 2000)          # 2 s
    assert max(abs(a - b) for a, b in zip(x1, x)) < 1e-9
    # 1 % more speed on every rotor: climbs at g ((1.01)^2 - 1), nothing else moves
    dx = _d(x, [1.01 * WH] * 4)
    assert dx[VZ] == pytest.approx(G * (1.01 ** 2 - 1.0), rel=1e-9)
    assert all(abs(dx[i]) < 1e-12 for i in (P, Q, R, VX, VY))


def test_free_fall_is_exact_parabola():
    """Rotors off: z = z0 - g t^2 / 2 and RK4 integrates a quadratic exactly."""
    x = hover_state(z_m=100.0)
    x[VX] = 2.0
    x1 = rk4_steps(0.0, x, [0.0] * 4, C, 1e-3, 1500)
    t = 1.5
    assert x1[Z] == pytest.approx(100.0 - 0.5 * G * t * t, abs=1e-9)
    assert x1[VZ] == pytest.approx(-G * t, abs=1e-9)
    assert x1[X] == pytest.approx(2.0 * t, abs=1e-9)


def test_thrust_tilted_by_theta_accelerates_along_R_e3():
    """eq (15): with U1 = m g at pitch theta (nose down, +x), x'' = g sin(theta), z'' = g (cos(theta) - 1);
    roll phi > 0 pushes toward -y (frames.md)."""
    th = 0.3
    x = hover_state()
    x[THETA] = th
    d = _d(x, [WH] * 4)
    assert d[VX] == pytest.approx(G * math.sin(th), rel=1e-12)
    assert d[VZ] == pytest.approx(G * (math.cos(th) - 1.0), rel=1e-12)
    assert d[VY] == pytest.approx(0.0, abs=1e-12)
    x = hover_state()
    x[PHI] = 0.2
    assert _d(x, [WH] * 4)[VY] == pytest.approx(-G * math.sin(0.2), rel=1e-12)
    # with yaw psi the thrust direction turns with the heading
    x = hover_state(psi_rad=math.pi / 2)
    x[THETA] = th
    d = _d(x, [WH] * 4)
    assert d[VY] == pytest.approx(G * math.sin(th), rel=1e-12) and abs(d[VX]) < 1e-12


def test_torque_free_rotation_and_free_fall_conserve_energy():
    """Rotors off, no drag: the Euler rows (-w x Iw, E7) conserve rotational kinetic energy, gravity keeps
    translational + potential constant. Large rates, so the a1/a3/a5 terms matter."""
    x = hover_state(z_m=10.0)
    x[P], x[Q], x[R] = 4.0, -3.0, 6.0
    x[VX], x[VY], x[VZ] = 1.0, -2.0, 3.0
    e0 = mechanical_energy_J(x, C, AF)
    x1 = rk4_steps(0.0, x, [0.0] * 4, C, 1e-3, 3000)
    assert mechanical_energy_J(x1, C, AF) == pytest.approx(e0, rel=1e-9)
    # and the rates really changed (the test would be vacuous for a symmetric body)
    assert abs(x1[P] - 4.0) > 0.1


def test_pitch_row_uses_U3_and_b2_not_the_roll_input():
    """Errata E11: eq (21) row 4 as printed has b1*U2; corrected it is b2*U3 (and a4 Omega, not x4 Omega)."""
    w = [WH - 10.0, WH, WH + 10.0, WH]        # U3 = b l (w3^2 - w1^2) > 0, U2 = 0, U4 = 0
    u1, u2, u3, u4, om = rotor_inputs(w, C)
    assert u2 == 0.0 and u3 > 0 and om == 0.0
    d = _d(hover_state(), w)
    assert d[Q] == pytest.approx(u3 / AF.iyy_kg_m2, rel=1e-12)     # b2 = 1/Iy (E12), not l/Iy
    assert d[P] == 0.0 and d[R] == pytest.approx(u4 / AF.izz_kg_m2, abs=1e-15)


def test_gyroscopic_terms_have_the_newton_euler_signs():
    """-w x h with h = (0, 0, Jr Omega): p' gets -Jr q Omega / Ix, q' gets +Jr p Omega / Iy (E7, E8)."""
    w = [WH - 20.0, WH + 20.0, WH - 20.0, WH + 20.0]     # Omega = w2 + w4 - w1 - w3 = 80
    om = rotor_inputs(w, C)[4]
    assert om == pytest.approx(80.0)
    x = hover_state()
    x[Q] = 1.0
    d = derivative(0.0, x, (0.0, 0.0, 0.0, 0.0, om), C)
    assert d[P] == pytest.approx(-AF.rotor_inertia_kg_m2 * om / AF.ixx_kg_m2, rel=1e-12)
    x = hover_state()
    x[P] = 1.0
    d = derivative(0.0, x, (0.0, 0.0, 0.0, 0.0, om), C)
    assert d[Q] == pytest.approx(AF.rotor_inertia_kg_m2 * om / AF.iyy_kg_m2, rel=1e-12)


def test_omega_sign_matches_the_yaw_torque():
    """Errata E9: U4 = d(w1^2 + w3^2 - w2^2 - w4^2) > 0 means rotors 1, 3 (CW, momentum along -z_b) are
    faster; then the rotors' momentum Jr*Omega about +z_b must be negative: U4 and Omega have opposite signs."""
    w = [WH + 15.0, WH - 15.0, WH + 15.0, WH - 15.0]
    _, _, _, u4, om = rotor_inputs(w, C)
    assert u4 > 0 and om < 0
    assert (w[0] - w[1] + w[2] - w[3]) > 0     # the paper's printed Omega would have the wrong sign


def _trajectory(h, n):
    x = hover_state()
    x[P], x[Q], x[R], x[VX] = 0.5, -0.4, 0.8, 1.0
    w = [WH + 30.0, WH - 10.0, WH + 5.0, WH - 25.0]
    return rk4_steps(0.0, x, w, C, h, n)


def test_rk4_error_shrinks_16x_when_the_step_halves():
    T = 1.0
    ref = _trajectory(T / 8000, 8000)
    errs = []
    for n in (50, 100, 200):
        x = _trajectory(T / n, n)
        errs.append(max(abs(a - b) for a, b in zip(x, ref)))
    r1, r2 = errs[0] / errs[1], errs[1] / errs[2]
    assert 13.0 < r1 < 19.0 and 13.0 < r2 < 19.0, (errs, r1, r2)


def test_unrolled_rk4_equals_textbook_rk4_on_floats_and_arrays():
    af = dataclasses.replace(AF, linear_drag_N_s_m=0.25)
    c = coefficients(af)
    rng = random.Random(7)
    wind = (1.5, -0.5, 0.3)
    for _ in range(20):
        x = [rng.uniform(-1, 1) for _ in range(12)]
        w = [rng.uniform(0, 320) for _ in range(4)]
        a = rk4_step(0.0, x, w, c, 2e-3, wind)
        b = rk4_step_reference(0.0, x, w, c, 2e-3, wind)
        assert max(abs(i - j) for i, j in zip(a, b)) < 1e-13
    # arrays of N vehicles give, per element, the float result
    N = 5
    xs = [np.array([rng.uniform(-1, 1) for _ in range(N)]) for _ in range(12)]
    ws = [np.array([rng.uniform(100, 320) for _ in range(N)]) for _ in range(4)]
    got = rk4_steps(0.0, xs, ws, c, 1e-3, 3, wind, trig=np)
    for k in range(N):
        one = rk4_steps(0.0, [v[k] for v in xs], [v[k] for v in ws], c, 1e-3, 3, wind)
        assert max(abs(got[i][k] - one[i]) for i in range(12)) < 1e-13


def test_linear_drag_settles_at_wind_speed():
    """With drag c, hover thrust and a horizontal wind, the vehicle drifts to the wind speed (dv/dt -> 0)."""
    af = dataclasses.replace(AF, linear_drag_N_s_m=0.3)
    c = coefficients(af)
    x = hover_state()
    x1 = rk4_steps(0.0, x, [af.omega_hover_rad_s] * 4, c, 1e-3, 30000, wind=(2.0, -1.0, 0.0))
    assert x1[VX] == pytest.approx(2.0, abs=1e-3) and x1[VY] == pytest.approx(-1.0, abs=1e-3)
    assert abs(x1[VZ]) < 1e-9


def test_state_index_layout_is_the_papers():
    assert (PHI, P, THETA, Q, PSI, R, Z, VZ, X, VX, Y, VY) == tuple(range(12))
    assert model.N_STATE == 12
