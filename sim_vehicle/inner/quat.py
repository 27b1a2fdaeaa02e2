"""Hamilton quaternions (w, x, y, z) and 3-vectors as tuples: the few operations the inner loops need.

A quaternion q rotates body vectors into the world frame (here NED / FRD, the autopilots' frames):
v_world = q v_body q*. Plain floats, no numpy: the inner loops run every physics step (1 kHz).
"""
from __future__ import annotations

import math


def mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def conj(q):
    return (q[0], -q[1], -q[2], -q[3])


def normalize(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n) if n > 0.0 else (1.0, 0.0, 0.0, 0.0)


def canonical(q):
    """The same rotation with w >= 0 (the shorter way round)."""
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def rotate(q, v):
    """q v q* (body -> world for a body-to-world q)."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 (q_vec x v); v' = v + w t + q_vec x t
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def from_rotation_vector(v):
    """exp of a rotation vector [rad] (axis * angle)."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if a < 1e-12:
        return normalize((1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]))
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), v[0] * s, v[1] * s, v[2] * s)


def to_rotation_vector(q):
    """log of a unit quaternion: axis * angle [rad], angle in [0, pi] (ArduPilot Quaternion::to_axis_angle)."""
    q = canonical(q)
    s = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if s < 1e-12:
        return (2.0 * q[1], 2.0 * q[2], 2.0 * q[3])
    a = 2.0 * math.atan2(s, q[0])
    return (q[1] * a / s, q[2] * a / s, q[3] * a / s)
