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


def dcm_z(q):
    """Third column of the rotation matrix: the body z axis expressed in the world frame."""
    w, x, y, z = q
    return (2.0 * (w * y + x * z), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z)


def from_two_vectors(src, dst, eps=1e-5):
    """The shortest rotation taking direction src to direction dst (PX4 matrix::Quaternion(src, dst))."""
    cx, cy, cz = src[1] * dst[2] - src[2] * dst[1], src[2] * dst[0] - src[0] * dst[2], src[0] * dst[1] - src[1] * dst[0]
    dot = src[0] * dst[0] + src[1] * dst[1] + src[2] * dst[2]
    if math.sqrt(cx * cx + cy * cy + cz * cz) < eps and dot < 0.0:
        ax, ay, az = abs(src[0]), abs(src[1]), abs(src[2])       # opposite: any axis orthogonal to src
        if ax < ay:
            e = (1.0, 0.0, 0.0) if ax < az else (0.0, 0.0, 1.0)
        else:
            e = (0.0, 1.0, 0.0) if ay < az else (0.0, 0.0, 1.0)
        cx, cy, cz = src[1] * e[2] - src[2] * e[1], src[2] * e[0] - src[0] * e[2], src[0] * e[1] - src[1] * e[0]
        return normalize((0.0, cx, cy, cz))
    n2 = (src[0] ** 2 + src[1] ** 2 + src[2] ** 2) * (dst[0] ** 2 + dst[1] ** 2 + dst[2] ** 2)
    return normalize((dot + math.sqrt(n2), cx, cy, cz))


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
