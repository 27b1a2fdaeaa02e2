"""Attitude kinematics of the plant: how the Euler angles (phi, theta, psi) [rad] move with the rates (p, q, r).

Paper frame (quadlink.core.model): world z UP, body FLU, Euler ZYX (R = Rz(psi) Ry(theta) Rx(phi), body -> world).

    "paper"  the paper's small-angle kinematics (eq 21 odd rows): phi' = p, theta' = q, psi' = r, so x2, x4, x6
             are at once Euler rates and body rates. `quadlink simulate`, the demo (Table I) and
             `sim-vehicle --inner-loop paper` keep it: the paper's results are reproduced on the paper's model.
    "rigid"  a rigid body: (p, q, r) are the body angular velocity [rad/s] about body x, y, z (FLU), and the
             ZYX Euler angles move as
                 phi'   = p + (q sin phi + r cos phi) tan theta
                 theta' = q cos phi - r sin phi
                 psi'   = (q sin phi + r cos phi) / cos theta
             (singular at theta = +-90 deg, outside every flight envelope here). The rows of eq (21) for
             p', q', r' are already Euler's rigid-body equations in body rates, so only the kinematic rows change.
             Real PX4 / ArduPilot vehicles, RotorPy and sim_vehicle's own PX4 / ArduPilot inner loops fly this.

The difference is first order in the tilt: yawing at r with p = q = 0 turns the paper plant's Euler tilt with the
heading (the thrust direction rotates in the world), while a rigid body's thrust direction stays world-fixed.
Pure functions; floats or numpy arrays (pass trig=numpy).
"""
from __future__ import annotations

import math

KINEMATICS = ("paper", "rigid")


def check(kinematics: str) -> str:
    """The name, or ValueError naming the choices (a bad name never silently falls back)."""
    if kinematics not in KINEMATICS:
        raise ValueError(f"kinematics must be one of {', '.join(KINEMATICS)}, got {kinematics!r}")
    return kinematics


def euler_rates(phi, theta, p, q, r, trig=math):
    """Rigid body: (phi', theta', psi') [rad/s] of the ZYX Euler angles for body rates (p, q, r) [rad/s] FLU."""
    sp, cp = trig.sin(phi), trig.cos(phi)
    w = q * sp + r * cp                         # the body rate component about the tilted-frame's vertical
    ct = trig.cos(theta)
    return p + w * trig.sin(theta) / ct, q * cp - r * sp, w / ct


def body_rates(phi, theta, phi_dot, theta_dot, psi_dot, trig=math):
    """Rigid body: the body rates (p, q, r) [rad/s] FLU that move the ZYX Euler angles at (phi', theta', psi')
    [rad/s] (the inverse of euler_rates)."""
    sp, cp = trig.sin(phi), trig.cos(phi)
    st, ct = trig.sin(theta), trig.cos(theta)
    return (phi_dot - psi_dot * st,
            theta_dot * cp + psi_dot * sp * ct,
            -theta_dot * sp + psi_dot * cp * ct)
