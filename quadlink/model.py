"""The paper's quadrotor model, eqs (15)-(21), corrected (docs/model.md, errata E7-E13).

Paper frame throughout: world z UP, body FLU, "+" layout, rotor 1 front, 2 right, 3 back, 4 left;
rotors 1 and 3 spin CW seen from above, 2 and 4 CCW. Euler ZYX; the paper's small-angle assumption
eta_dot ~ (p, q, r) is kept, so x2, x4, x6 are both Euler rates and body rates.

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

from .params import Airframe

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


def derivative(t, x, u, c: Coefficients, wind=(0.0, 0.0, 0.0), trig=math):
    """State derivative f(t, x, u) of eq (21), corrected; returns a tuple of 12 components.

    u = (U1 [N], U2, U3, U4 [N m], Omega [rad/s]) as returned by rotor_inputs (errata E13: Omega is an
    input, a function of the rotor speeds, not a state).
    t is unused (the model is time-invariant) but kept for the f(t, x, u, params) convention.
    wind: air velocity (x, y, z) [m/s] in the paper's world frame; acts only through linear_drag_N_s_m.
    """
    phi, p, th, q, psi, r, _z, vz, _x, vx, _y, vy = x
    u1, u2, u3, u4, om = u
    sphi, cphi = trig.sin(phi), trig.cos(phi)
    sth, cth = trig.sin(th), trig.cos(th)
    spsi, cpsi = trig.sin(psi), trig.cos(psi)
    f_m = u1 / c.mass_kg                       # specific thrust [m/s^2]
    kd = c.linear_drag_N_s_m / c.mass_kg       # drag per mass [1/s]
    ux = cphi * sth * cpsi + sphi * spsi       # eq (21) u_x, = column 3 of R (eq 15), errata E3
    uy = cphi * sth * spsi - sphi * cpsi       # eq (21) u_y
    return (
        p,                                                  # x1' = x2
        q * r * c.a1 + c.a2 * q * om + c.b1 * u2,           # x2' eq (21) row 2 / (17) row 1, E8
        q,                                                  # x3' = x4
        p * r * c.a3 + c.a4 * p * om + c.b2 * u3,           # x4' eq (21) row 4 corrected, E11
        r,                                                  # x5' = x6
        p * q * c.a5 + c.b3 * u4,                           # x6' eq (21) row 6
        vz,                                                 # x7' = x8
        cphi * cth * f_m - c.gravity_m_s2 - kd * (vz - wind[2]),   # x8' eq (21) row 8 / (15)
        vx,                                                 # x9' = x10
        ux * f_m - kd * (vx - wind[0]),                     # x10' eq (21) row 10
        vy,                                                 # x11' = x12
        uy * f_m - kd * (vy - wind[1]),                     # x12' eq (21) row 12
    )


def rk4_step(t, x, w, c: Coefficients, h, wind=(0.0, 0.0, 0.0), trig=math):
    """One classical Runge-Kutta step of length h [s] with the rotor speeds w held (zero-order hold).

    Returns the new state as a list (floats or arrays, as given). Same arithmetic as the textbook RK4 over
    derivative() (rk4_step_reference; tests/test_model.py checks they agree) but unrolled for speed."""
    return rk4_steps(t, x, w, c, h, 1, wind, trig)


def rk4_steps(t, x, w, c: Coefficients, h, n: int, wind=(0.0, 0.0, 0.0), trig=math):
    """n RK4 steps of length h with the rotor speeds w held (zero-order hold between controller ticks).

    Unrolled for speed (issue 2: >= 50x real time in pure Python): the four stages only need the angles,
    rates and velocities, because the angle/position rows of eq (21) are x_(2i-1)' = x_(2i); eqs (19)-(20)
    and every coefficient are evaluated once for all n steps. Rows, as in derivative():
        p'  = q (r a1 + a2 Omega) + b1 U2         eq (21) row 2, (17) row 1 with E8, E12
        q'  = p (r a3 + a4 Omega) + b2 U3         eq (21) row 4 corrected (E11)
        r'  = p q a5 + b3 U4                      eq (21) row 6
        vz' = cphi cth U1/m - g                   eq (21) row 8, (15)
        vx' = (cphi sth cpsi + sphi spsi) U1/m    eq (21) row 10 (u_x = R e3, E3)
        vy' = (cphi sth spsi - sphi cpsi) U1/m    eq (21) row 12
    minus the optional linear drag kd (v - wind)."""
    w1, w2, w3, w4 = w
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    b = c.thrust_coeff_N_s2
    bl = b * c.arm_length_m
    om = w2 + w4 - w1 - w3          # Omega, errata E9 (as in rotor_inputs)
    sin, cos = trig.sin, trig.cos
    a1, a3, a5 = c.a1, c.a3, c.a5
    a2om, a4om = c.a2 * om, c.a4 * om
    t2, t4, t6 = c.b1 * bl * (s4 - s2), c.b2 * bl * (s3 - s1), c.b3 * c.drag_coeff_N_m_s2 * (s1 + s3 - s2 - s4)
    f_m = b * (s1 + s2 + s3 + s4) / c.mass_kg
    g = c.gravity_m_s2
    kd = c.linear_drag_N_s_m / c.mass_kg
    wx, wy, wz = wind
    hh = 0.5 * h
    h6 = h / 6.0
    if type(kd) is float and kd == 0.0:
        # no translational drag (the paper): the same arithmetic without the -kd (v - wind) terms, which
        # would only subtract exact zeros (so results are bit-identical to the general path below)
        for _ in range(n):
            phi, p, th, q, psi, r, z, vz, xx, vx, y, vy = x
            # stage 1
            sphi, cphi = sin(phi), cos(phi); sth, cth = sin(th), cos(th); spsi, cpsi = sin(psi), cos(psi)
            cf = cphi * f_m; cfs = cf * sth; sf = sphi * f_m
            dp1 = q * (r * a1 + a2om) + t2; dq1 = p * (r * a3 + a4om) + t4; dr1 = p * q * a5 + t6
            az1 = cf * cth - g; ax1 = cfs * cpsi + sf * spsi; ay1 = cfs * spsi - sf * cpsi
            p2 = p + hh * dp1; q2 = q + hh * dq1; r2 = r + hh * dr1; vz2 = vz + hh * az1; vx2 = vx + hh * ax1; vy2 = vy + hh * ay1
            # stage 2
            a = phi + hh * p; sphi, cphi = sin(a), cos(a)
            a = th + hh * q; sth, cth = sin(a), cos(a)
            a = psi + hh * r; spsi, cpsi = sin(a), cos(a)
            cf = cphi * f_m; cfs = cf * sth; sf = sphi * f_m
            dp2 = q2 * (r2 * a1 + a2om) + t2; dq2 = p2 * (r2 * a3 + a4om) + t4; dr2 = p2 * q2 * a5 + t6
            az2 = cf * cth - g; ax2 = cfs * cpsi + sf * spsi; ay2 = cfs * spsi - sf * cpsi
            p3 = p + hh * dp2; q3 = q + hh * dq2; r3 = r + hh * dr2; vz3 = vz + hh * az2; vx3 = vx + hh * ax2; vy3 = vy + hh * ay2
            # stage 3
            a = phi + hh * p2; sphi, cphi = sin(a), cos(a)
            a = th + hh * q2; sth, cth = sin(a), cos(a)
            a = psi + hh * r2; spsi, cpsi = sin(a), cos(a)
            cf = cphi * f_m; cfs = cf * sth; sf = sphi * f_m
            dp3 = q3 * (r3 * a1 + a2om) + t2; dq3 = p3 * (r3 * a3 + a4om) + t4; dr3 = p3 * q3 * a5 + t6
            az3 = cf * cth - g; ax3 = cfs * cpsi + sf * spsi; ay3 = cfs * spsi - sf * cpsi
            p4 = p + h * dp3; q4 = q + h * dq3; r4 = r + h * dr3; vz4 = vz + h * az3; vx4 = vx + h * ax3; vy4 = vy + h * ay3
            # stage 4
            a = phi + h * p3; sphi, cphi = sin(a), cos(a)
            a = th + h * q3; sth, cth = sin(a), cos(a)
            a = psi + h * r3; spsi, cpsi = sin(a), cos(a)
            cf = cphi * f_m; cfs = cf * sth; sf = sphi * f_m
            dp4 = q4 * (r4 * a1 + a2om) + t2; dq4 = p4 * (r4 * a3 + a4om) + t4; dr4 = p4 * q4 * a5 + t6
            az4 = cf * cth - g; ax4 = cfs * cpsi + sf * spsi; ay4 = cfs * spsi - sf * cpsi
            x = [phi + h6 * (p + 2.0 * (p2 + p3) + p4), p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4),
                 th + h6 * (q + 2.0 * (q2 + q3) + q4), q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4),
                 psi + h6 * (r + 2.0 * (r2 + r3) + r4), r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4),
                 z + h6 * (vz + 2.0 * (vz2 + vz3) + vz4), vz + h6 * (az1 + 2.0 * (az2 + az3) + az4),
                 xx + h6 * (vx + 2.0 * (vx2 + vx3) + vx4), vx + h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4),
                 y + h6 * (vy + 2.0 * (vy2 + vy3) + vy4), vy + h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4)]
        return x
    for _ in range(n):
        phi, p, th, q, psi, r, z, vz, xx, vx, y, vy = x
        # stage 1
        sphi, cphi = sin(phi), cos(phi); sth, cth = sin(th), cos(th); spsi, cpsi = sin(psi), cos(psi)
        cf = cphi * f_m; cfs = cf * sth; sf = sphi * f_m
        dp1 = q * (r * a1 + a2om) + t2; dq1 = p * (r * a3 + a4om) + t4; dr1 = p * q * a5 + t6
        az1 = cf * cth - g - kd * (vz - wz); ax1 = cfs * cpsi + sf * spsi - kd * (vx - wx); ay1 = cfs * spsi - sf * cpsi - kd * (vy - wy)
        p2 = p + hh * dp1; q2 = q + hh * dq1; r2 = r + hh * dr1; vz2 = vz + hh * az1; vx2 = vx + hh * ax1; vy2 = vy + hh * ay1
        # stage 2
        a = phi + hh * p; sphi, cphi = sin(a), cos(a)
        a = th + hh * q; sth, cth = sin(a), cos(a)
        a = psi + hh * r; spsi, cpsi = sin(a), cos(a)
        cf = cphi * f_m; cfs = cf * sth; sf = sphi * f_m
        dp2 = q2 * (r2 * a1 + a2om) + t2; dq2 = p2 * (r2 * a3 + a4om) + t4; dr2 = p2 * q2 * a5 + t6
        az2 = cf * cth - g - kd * (vz2 - wz); ax2 = cfs * cpsi + sf * spsi - kd * (vx2 - wx); ay2 = cfs * spsi - sf * cpsi - kd * (vy2 - wy)
        p3 = p + hh * dp2; q3 = q + hh * dq2; r3 = r + hh * dr2; vz3 = vz + hh * az2; vx3 = vx + hh * ax2; vy3 = vy + hh * ay2
        # stage 3
        a = phi + hh * p2; sphi, cphi = sin(a), cos(a)
        a = th + hh * q2; sth, cth = sin(a), cos(a)
        a = psi + hh * r2; spsi, cpsi = sin(a), cos(a)
        cf = cphi * f_m; cfs = cf * sth; sf = sphi * f_m
        dp3 = q3 * (r3 * a1 + a2om) + t2; dq3 = p3 * (r3 * a3 + a4om) + t4; dr3 = p3 * q3 * a5 + t6
        az3 = cf * cth - g - kd * (vz3 - wz); ax3 = cfs * cpsi + sf * spsi - kd * (vx3 - wx); ay3 = cfs * spsi - sf * cpsi - kd * (vy3 - wy)
        p4 = p + h * dp3; q4 = q + h * dq3; r4 = r + h * dr3; vz4 = vz + h * az3; vx4 = vx + h * ax3; vy4 = vy + h * ay3
        # stage 4
        a = phi + h * p3; sphi, cphi = sin(a), cos(a)
        a = th + h * q3; sth, cth = sin(a), cos(a)
        a = psi + h * r3; spsi, cpsi = sin(a), cos(a)
        cf = cphi * f_m; cfs = cf * sth; sf = sphi * f_m
        dp4 = q4 * (r4 * a1 + a2om) + t2; dq4 = p4 * (r4 * a3 + a4om) + t4; dr4 = p4 * q4 * a5 + t6
        az4 = cf * cth - g - kd * (vz4 - wz); ax4 = cfs * cpsi + sf * spsi - kd * (vx4 - wx); ay4 = cfs * spsi - sf * cpsi - kd * (vy4 - wy)
        x = [phi + h6 * (p + 2.0 * (p2 + p3) + p4), p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4),
             th + h6 * (q + 2.0 * (q2 + q3) + q4), q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4),
             psi + h6 * (r + 2.0 * (r2 + r3) + r4), r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4),
             z + h6 * (vz + 2.0 * (vz2 + vz3) + vz4), vz + h6 * (az1 + 2.0 * (az2 + az3) + az4),
             xx + h6 * (vx + 2.0 * (vx2 + vx3) + vx4), vx + h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4),
             y + h6 * (vy + 2.0 * (vy2 + vy3) + vy4), vy + h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4)]
    return x


def rk4_step_reference(t, x, w, c: Coefficients, h, wind=(0.0, 0.0, 0.0), trig=math):
    """Textbook RK4 over derivative(): the slow, obviously-correct version rk4_step is tested against."""
    f = derivative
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
