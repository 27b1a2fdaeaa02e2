"""The paper's quadrotor model, eqs (15)-(21), corrected (docs/model.md, errata E7-E13).

Paper frame throughout: world z UP, body FLU, "+" layout, rotor 1 front, 2 right, 3 back, 4 left;
rotors 1 and 3 spin CW seen from above, 2 and 4 CCW. Euler ZYX. Kinematics (quadlink.core.kinematics): by default
(kinematics="paper") the paper's small-angle assumption eta_dot ~ (p, q, r) is kept, so x2, x4, x6 are both
Euler rates and body rates; kinematics="rigid" integrates a rigid body's ZYX kinematics instead, x2, x4, x6 then
being the body rates p, q, r [rad/s] FLU (sim_vehicle's PX4 / ArduPilot inner loops fly that).

Every function here is pure and works unchanged on Python floats (one vehicle) and on numpy arrays
of shape (N,) per state component (N vehicles at once): states are sequences of 12 components,
rotor speeds sequences of 4, coefficients floats or (N,) arrays. Pass trig=numpy for arrays.

State x (the paper's x1..x12, 0-based here):
    0 phi [rad]   1 phi_dot [rad/s]   2 theta [rad]  3 theta_dot [rad/s]  4 psi [rad]  5 psi_dot [rad/s]
    6 z [m, up]   7 z_dot [m/s]       8 x [m]        9 x_dot [m/s]       10 y [m]     11 y_dot [m/s]
Input w: rotor speeds w1..w4 [rad/s].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from quadlink.core import kinematics as _kin
from quadlink.core.params import Airframe

PHI, P, THETA, Q, PSI, R, Z, VZ, X, VX, Y, VY = range(12)
N_STATE = 12


@dataclass(frozen=True)
class Coefficients:
    """The constants of eq (21), derived once from an Airframe. Fields are floats or (N,) arrays."""

    a1: Any   # (Iy - Iz)/Ix            [-]
    a2: Any   # -Jr/Ix                  [s] times Omega -> rad/s^2 per rad/s
    a3: Any   # (Iz - Ix)/Iy            [-]
    a4: Any   # +Jr/Iy                  (E7/E11: opposite sign to a2 is correct)
    a5: Any   # (Ix - Iy)/Iz            [-]
    b1: Any   # 1/Ix  [1/(kg m^2)]      (E12: U2 is a torque, so not l/Ix)
    b2: Any   # 1/Iy
    b3: Any   # 1/Iz
    mass_kg: Any
    gravity_m_s2: Any
    thrust_coeff_N_s2: Any    # b
    drag_coeff_N_m_s2: Any    # d
    arm_length_m: Any         # l
    rotor_inertia_kg_m2: Any  # Jr
    linear_drag_N_s_m: Any    # translational drag (0 = paper)
    omega_max_rad_s: Any


def coefficients(af: Airframe) -> Coefficients:
    ix, iy, iz, jr = af.ixx_kg_m2, af.iyy_kg_m2, af.izz_kg_m2, af.rotor_inertia_kg_m2
    return Coefficients(
        a1=(iy - iz) / ix, a2=-jr / ix, a3=(iz - ix) / iy, a4=jr / iy, a5=(ix - iy) / iz,   # eq (21)
        b1=1.0 / ix, b2=1.0 / iy, b3=1.0 / iz,                                                # eq (18), E12
        mass_kg=af.mass_kg, gravity_m_s2=af.gravity_m_s2, thrust_coeff_N_s2=af.thrust_coeff_N_s2,
        drag_coeff_N_m_s2=af.drag_coeff_N_m_s2, arm_length_m=af.arm_length_m, rotor_inertia_kg_m2=jr,
        linear_drag_N_s_m=af.linear_drag_N_s_m, omega_max_rad_s=af.omega_max_rad_s)


def rotor_inputs(w, c: Coefficients):
    """Rotor speeds [rad/s] -> (U1 [N], U2 [N m], U3 [N m], U4 [N m], Omega [rad/s]).

    eq (19): U1 = b(w1^2 + w2^2 + w3^2 + w4^2)
    eq (20): U2 = b l (w4^2 - w2^2), U3 = b l (w3^2 - w1^2), U4 = d (w1^2 + w3^2 - w2^2 - w4^2)
    Omega, errata E9: the rotor momentum about +z_body is Jr*(w2 + w4 - w1 - w3) for the spin directions
    that make U4's sign right, so Omega = w2 + w4 - w1 - w3 (the paper prints the opposite sign).
    """
    w1, w2, w3, w4 = w
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    b, bl = c.thrust_coeff_N_s2, c.thrust_coeff_N_s2 * c.arm_length_m
    return (b * (s1 + s2 + s3 + s4), bl * (s4 - s2), bl * (s3 - s1),
            c.drag_coeff_N_m_s2 * (s1 + s3 - s2 - s4), w2 + w4 - w1 - w3)


def _eq21(c: Coefficients, u, wind, trig):
    """The dynamic rows of eq (21), corrected, for fixed inputs u = (U1, U2, U3, U4, Omega).

    Returns accel(phi, p, theta, q, psi, r, vz, vx, vy) -> (p', q', r', vz', vx', vy'). This is the ONE place
    the model's equations are written; derivative() and the RK4 integrators both call it.
    """
    u1, u2, u3, u4, om = u
    a1, a3, a5 = c.a1, c.a3, c.a5
    a2om, a4om = c.a2 * om, c.a4 * om                  # gyroscopic terms a2 x4 Omega, a4 x2 Omega (E8, E9)
    t2, t4, t6 = c.b1 * u2, c.b2 * u3, c.b3 * u4       # b1 U2, b2 U3, b3 U4 (eq 18, E11, E12)
    f_m = u1 / c.mass_kg                               # specific thrust U1/m [m/s^2]
    g = c.gravity_m_s2
    kd = c.linear_drag_N_s_m / c.mass_kg               # translational drag per mass [1/s] (0 = the paper)
    # no drag on any vehicle: the drag rows are skipped (x - 0 (v - w) is x for every finite v, so the result is the
    # same bits; the batch engine saves 9 of its ~30 array operations per evaluation)
    # (a float kd and the math module are tested first: a missed hasattr / getattr costs more than the test, and
    # sim_vehicle builds this once per control period)
    drag = kd != 0.0 if type(kd) is float else bool(kd.any()) if hasattr(kd, "any") else kd != 0.0
    wx, wy, wz = wind
    sin, cos = trig.sin, trig.cos
    # arrays: cos of roll/pitch from their sine (ops.cos_from_sin)
    cos_tilt = None if trig is math else getattr(trig, "cos_tilt", None)

    def accel(phi, p, th, q, psi, r, vz, vx, vy):
        sphi = sin(phi)
        sth = sin(th)
        if cos_tilt is None:
            cphi, cth = cos(phi), cos(th)
        else:
            cphi, cth = cos_tilt(phi, sphi), cos_tilt(th, sth)
        spsi, cpsi = sin(psi), cos(psi)
        cf = cphi * f_m
        sf = sphi * f_m
        az = cf * cth - g                                          # x8'  row 8 = (15) row 3
        ax = cf * sth * cpsi + sf * spsi                           # x10' row 10: u_x U1/m, u_x = (R e3)_x (E3)
        ay = cf * sth * spsi - sf * cpsi                           # x12' row 12: u_y U1/m
        if drag:                                                   # - kd (v - wind) on each axis
            az, ax, ay = az - kd * (vz - wz), ax - kd * (vx - wx), ay - kd * (vy - wy)
        return (q * (r * a1 + a2om) + t2,                          # x2'  row 2 = (17) row 1 (E8)
                p * (r * a3 + a4om) + t4,                          # x4'  row 4 corrected (E11)
                p * q * a5 + t6,                                   # x6'  row 6
                az, ax, ay)
    return accel


def derivative(t, x, u, c: Coefficients, wind=(0.0, 0.0, 0.0), trig=math, kinematics: str = "paper"):
    """State derivative f(t, x, u) of eq (21), corrected; returns a tuple of 12 components.

    u = (U1 [N], U2, U3, U4 [N m], Omega [rad/s]) as returned by rotor_inputs (errata E13: Omega is an
    input, a function of the rotor speeds, not a state).
    t is unused (the model is time-invariant) but kept for the f(t, x, u, params) convention.
    wind: air velocity (x, y, z) [m/s] in the paper's world frame; acts only through linear_drag_N_s_m.
    kinematics: "paper" (eq 21: phi' = p, theta' = q, psi' = r) or "rigid" (ZYX rigid body, kinematics.py).
    """
    phi, p, th, q, psi, r, _z, vz, _x, vx, _y, vy = x
    dp, dq, dr, dvz, dvx, dvy = _eq21(c, u, wind, trig)(phi, p, th, q, psi, r, vz, vx, vy)
    if _kin.check(kinematics) == "rigid":
        dphi, dth, dpsi = _kin.euler_rates(phi, th, p, q, r, trig)
        return (dphi, dp, dth, dq, dpsi, dr, vz, dvz, vx, dvx, vy, dvy)
    return (p, dp, q, dq, r, dr, vz, dvz, vx, dvx, vy, dvy)   # x1' = x2, x3' = x4, ... (eq 21 odd rows)


def rk4_step(t, x, w, c: Coefficients, h, wind=(0.0, 0.0, 0.0), trig=math, kinematics: str = "paper"):
    """One classical Runge-Kutta step of length h [s] with the rotor speeds w held (zero-order hold).

    Returns the new state as a list (floats or arrays, as given)."""
    return rk4_steps(t, x, w, c, h, 1, wind, trig, kinematics)


def rk4_steps(t, x, w, c: Coefficients, h, n: int, wind=(0.0, 0.0, 0.0), trig=math, kinematics: str = "paper"):
    """n classical RK4 steps of length h with the rotor speeds w held (zero-order hold between ticks).

    Same arithmetic as the textbook RK4 over derivative() (rk4_step_reference; tests/test_model.py checks
    they agree), arranged for speed: eqs (19)-(20) and the coefficients are evaluated once for all n steps,
    and the stages carry only what they need, because the kinematic rows of eq (21) are x_(2i-1)' = x_(2i)."""
    return rk4_steps_with(x, _eq21(c, rotor_inputs(w, c), wind, trig), h, n, kinematics, trig)


def accel_of(w, c: Coefficients, wind=(0.0, 0.0, 0.0), trig=math):
    """The dynamic rows of eq (21) for rotor speeds w held: the `accel` rk4_steps_with integrates (a caller that
    holds w over several calls builds it once)."""
    return _eq21(c, rotor_inputs(w, c), wind, trig)


def rk4_steps_with(x, accel, h, n: int = 1, kinematics: str = "paper", trig=math):
    """rk4_steps with the rotor inputs already in `accel` (accel_of): the same arithmetic.

    kinematics "rigid": the same RK4 over the rigid body's ZYX kinematic rows (_rk4_steps_rigid)."""
    if _kin.check(kinematics) == "rigid":
        return _rk4_steps_rigid(x, accel, h, n, trig)
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(n):
        phi, p, th, q, psi, r, z, vz, xx, vx, y, vy = x
        dp1, dq1, dr1, az1, ax1, ay1 = accel(phi, p, th, q, psi, r, vz, vx, vy)
        p2, q2, r2 = p + hh * dp1, q + hh * dq1, r + hh * dr1
        vz2, vx2, vy2 = vz + hh * az1, vx + hh * ax1, vy + hh * ay1
        dp2, dq2, dr2, az2, ax2, ay2 = accel(phi + hh * p, p2, th + hh * q, q2, psi + hh * r, r2, vz2, vx2, vy2)
        p3, q3, r3 = p + hh * dp2, q + hh * dq2, r + hh * dr2
        vz3, vx3, vy3 = vz + hh * az2, vx + hh * ax2, vy + hh * ay2
        dp3, dq3, dr3, az3, ax3, ay3 = accel(phi + hh * p2, p3, th + hh * q2, q3, psi + hh * r2, r3, vz3, vx3, vy3)
        p4, q4, r4 = p + h * dp3, q + h * dq3, r + h * dr3
        vz4, vx4, vy4 = vz + h * az3, vx + h * ax3, vy + h * ay3
        dp4, dq4, dr4, az4, ax4, ay4 = accel(phi + h * p3, p4, th + h * q3, q4, psi + h * r3, r4, vz4, vx4, vy4)
        x = [phi + h6 * (p + 2.0 * (p2 + p3) + p4), p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4),
             th + h6 * (q + 2.0 * (q2 + q3) + q4), q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4),
             psi + h6 * (r + 2.0 * (r2 + r3) + r4), r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4),
             z + h6 * (vz + 2.0 * (vz2 + vz3) + vz4), vz + h6 * (az1 + 2.0 * (az2 + az3) + az4),
             xx + h6 * (vx + 2.0 * (vx2 + vx3) + vx4), vx + h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4),
             y + h6 * (vy + 2.0 * (vy2 + vy3) + vy4), vy + h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4)]
    return x


def _rk4_steps_rigid(x, accel, h, n, trig):
    """n classical RK4 steps with the rigid body's kinematic rows (kinematics.euler_rates) and eq (21)'s
    dynamic rows `accel`: the Euler-angle stages carry the Euler rates, not (p, q, r)."""
    hh = 0.5 * h
    h6 = h / 6.0
    rates = _kin.euler_rates

    def f(s):
        phi, p, th, q, psi, r, _z, vz, _x, vx, _y, vy = s
        dp, dq, dr, az, ax, ay = accel(phi, p, th, q, psi, r, vz, vx, vy)
        dphi, dth, dpsi = rates(phi, th, p, q, r, trig)
        return (dphi, dp, dth, dq, dpsi, dr, vz, az, vx, ax, vy, ay)
    for _ in range(n):
        k1 = f(x)
        k2 = f([a + hh * b for a, b in zip(x, k1)])
        k3 = f([a + hh * b for a, b in zip(x, k2)])
        k4 = f([a + h * b for a, b in zip(x, k3)])
        x = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
    return x


def rk4_step_reference(t, x, w, c: Coefficients, h, wind=(0.0, 0.0, 0.0), trig=math, kinematics: str = "paper"):
    """Textbook RK4 over derivative(): the slow, obviously-correct version rk4_step is tested against."""
    def f(t, x, u, c, wind, trig):
        return derivative(t, x, u, c, wind, trig, kinematics)
    u = rotor_inputs(w, c)
    k1 = f(t, x, u, c, wind, trig)
    hh = 0.5 * h
    k2 = f(t + hh, [a + hh * b for a, b in zip(x, k1)], u, c, wind, trig)
    k3 = f(t + hh, [a + hh * b for a, b in zip(x, k2)], u, c, wind, trig)
    k4 = f(t + h, [a + h * b for a, b in zip(x, k3)], u, c, wind, trig)
    h6 = h / 6.0
    return [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]


def hover_state(z_m: float = 0.0, x_m: float = 0.0, y_m: float = 0.0, psi_rad: float = 0.0) -> list:
    """A state at rest at the given position (paper frame)."""
    s = [0.0] * N_STATE
    s[Z], s[X], s[Y], s[PSI] = z_m, x_m, y_m, psi_rad
    return s


def mechanical_energy_J(x, c: Coefficients, af: Airframe):
    """Kinetic (translational + rotational, eq 2 with E1/E2) plus potential energy [J]."""
    m = c.mass_kg
    trans = 0.5 * m * (x[VX] ** 2 + x[VY] ** 2 + x[VZ] ** 2)
    rot = 0.5 * (af.ixx_kg_m2 * x[P] ** 2 + af.iyy_kg_m2 * x[Q] ** 2 + af.izz_kg_m2 * x[R] ** 2)
    return trans + rot + m * c.gravity_m_s2 * x[Z]
