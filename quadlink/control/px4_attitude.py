"""PX4's multicopter attitude and rate laws, written once for floats (ops=SCALAR) and arrays (ops=ARRAY).

Two callers: the PID baseline's attitude and rate stages (quadlink.control.pid: paper frame, floats or the
batch engine's arrays) and the bundled vehicle's PX4 inner loop (sim_vehicle.inner.px4: NED / FRD floats).
The laws are frame-free: q and qd rotate body vectors into one world frame, whichever the caller uses, and the
rates come out in that body frame.

- attitude_rate_setpoint: AttitudeControl::update (PX4 src/modules/mc_att_control/AttitudeControl, v1.14-v1.16;
  read for this, no code carried over): reduced attitude first (the shortest rotation of the body z axis onto
  the desired one), then the yaw part of the remaining rotation scaled by MC_YAW_WEIGHT; error
  e = 2 sign(qe_w) qe_vec of qe = q^-1 qd_weighted; rate setpoint = kp .* e (+ the yaw-rate feed-forward along
  the world z axis), clipped per axis. kp is (MC_ROLL_P, MC_PITCH_P, MC_YAW_P / MC_YAW_WEIGHT): PX4's
  setProportionalGain compensates the weight (rate_p_gains does that).
- rate_pid: RateControl::update (src/lib/rate_control/rate_control.cpp): torque = P e + I - D .* angular_accel
  (D on the measurement) + FF .* rate_sp; the integral grows with i_factor = max(0, 1 - (e / 400 deg/s)^2),
  not in a direction the allocator reports saturated, clipped to the integral limit, frozen while landed.

Left to each caller (they differ on purpose): how the angular acceleration is measured (the vehicle
differentiates the raw gyro through PX4's IMU_DGYRO_CUTOFF filter after an IMU_GYRO_CUTOFF gyro filter; the
PID differentiates the true rates at its own rate), the yaw-torque low-pass, and what the torque drives.
"""
from __future__ import annotations

import math

from quadlink.core.ops import SCALAR

I_FACTOR_RATE_RAD_S = math.radians(400.0)     # RateControl: the integral's growth falls to 0 at a 400 deg/s error
OPPOSITE_EPS = 1e-5                           # AttitudeControl: "thrust vectors opposite" threshold


def qmul(a, b):
    """Hamilton product a b of (w, x, y, z) quaternions (floats or arrays)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


def body_z(q):
    """Third column of the rotation matrix of the unit quaternion q: the body z axis in world coordinates."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def rate_p_gains(p_roll, p_pitch, p_yaw, yaw_weight):
    """(MC_ROLL_P, MC_PITCH_P, MC_YAW_P) -> the kp attitude_rate_setpoint takes (yaw P / yaw weight)."""
    return (p_roll, p_pitch, p_yaw / yaw_weight if yaw_weight > 1e-4 else p_yaw)


def _acos(v, ops):
    return 0.5 * math.pi - ops.asin(v)


def attitude_rate_setpoint(q, qd, kp, yaw_weight, rate_limit, ops=SCALAR, yawspeed_ff=None):
    """Body-rate setpoint [rad/s] from attitude q and setpoint qd (unit quaternions, body -> world).

    kp from rate_p_gains; yaw_weight in [0, 1]; rate_limit per axis [rad/s]; yawspeed_ff [rad/s] about the
    world z axis, or None."""
    ez, ezd = body_z(q), body_z(qd)
    cx, cy, cz = ez[1] * ezd[2] - ez[2] * ezd[1], ez[2] * ezd[0] - ez[0] * ezd[2], ez[0] * ezd[1] - ez[1] * ezd[0]
    dot = ez[0] * ezd[0] + ez[1] * ezd[1] + ez[2] * ezd[2]
    # the shortest rotation of ez onto ezd (matrix::Quaternion(src, dst) of unit vectors), world frame
    n = ops.maximum(ops.sqrt((1.0 + dot) ** 2 + cx * cx + cy * cy + cz * cz), 1e-12)
    red = ((1.0 + dot) / n, cx / n, cy / n, cz / n)
    # thrust vectors (nearly) opposite: no unique shortest rotation, full attitude control (as PX4)
    opposite = _opposite(red, cx, cy, cz, dot, ops)
    if ops is SCALAR:
        qr = qd if opposite else qmul(red, q)
    else:
        qr = tuple(ops.where(opposite, a, b) for a, b in zip(qd, qmul(red, q)))
    mix = qmul(qconj(qr), qd)
    sgn = ops.where(mix[0] >= 0.0, 1.0, -1.0)                  # canonical: the shorter way round
    w0, w3 = ops.clip(sgn * mix[0], -1.0, 1.0), ops.clip(sgn * mix[3], -1.0, 1.0)
    zero = 0.0 * w0
    qd_w = qmul(qr, (ops.cos(yaw_weight * _acos(w0, ops)), zero, zero, ops.sin(yaw_weight * ops.asin(w3))))
    qe = qmul(qconj(q), qd_w)
    s = ops.where(qe[0] >= 0.0, 2.0, -2.0)
    rate = [s * qe[1] * kp[0], s * qe[2] * kp[1], s * qe[3] * kp[2]]
    if yawspeed_ff is not None:
        w, x, y, z = q                                          # the world z axis in body coordinates
        zb = (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
        rate = [rate[i] + zb[i] * yawspeed_ff for i in range(3)]
    return tuple(ops.clip(rate[i], -rate_limit[i], rate_limit[i]) for i in range(3))


def _opposite(red, cx, cy, cz, dot, ops):
    big = 1.0 - OPPOSITE_EPS
    exact = (cx * cx + cy * cy + cz * cz < OPPOSITE_EPS * OPPOSITE_EPS) & (dot < 0.0) if ops is not SCALAR else \
        (cx * cx + cy * cy + cz * cz < OPPOSITE_EPS * OPPOSITE_EPS and dot < 0.0)
    if ops is SCALAR:
        return exact or abs(red[1]) > big or abs(red[2]) > big
    return exact | (ops.fabs(red[1]) > big) | (ops.fabs(red[2]) > big)


def rate_pid(rate, rate_sp, angular_accel, integral, kp, ki, kd, kff, int_lim, dt, ops=SCALAR, *,
             sat_pos=None, sat_neg=None, landed=False):
    """One RateControl::update: normalized torque per axis; `integral` (a 3-list) is updated in place.

    kp, ki, kd already multiplied by MC_*RATE_K; sat_pos / sat_neg: per axis, the allocator could not give
    more / less torque (the integral does not grow that way); landed: integral frozen."""
    err = [rate_sp[a] - rate[a] for a in range(3)]
    torque = tuple(kp[a] * err[a] + integral[a] - kd[a] * angular_accel[a] + kff[a] * rate_sp[a]
                   for a in range(3))
    if landed:
        return torque
    for a in range(3):
        e = err[a]
        if sat_pos is not None and sat_pos[a]:
            e = ops.minimum(e, 0.0)
        if sat_neg is not None and sat_neg[a]:
            e = ops.maximum(e, 0.0)
        f = e / I_FACTOR_RATE_RAD_S
        f = ops.maximum(1.0 - f * f, 0.0)
        v = integral[a] + f * ki[a] * e * dt
        integral[a] = ops.where(v == v, ops.clip(v, -int_lim[a], int_lim[a]), integral[a])   # NaN: keep
    return torque
