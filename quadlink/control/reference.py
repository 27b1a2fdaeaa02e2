"""Reference generation [ours]: the step shaper for x_d, y_d, z_d and the attitude command filter.

The paper feeds a raw step to laws that need the reference's first and second derivatives, and its
altitude surface asks for z_dot = alpha7 * 10 m = 30 m/s at t = 0 -- far beyond what a T/W = 2 vehicle
can do, so the real loop saturates (errata T1). We therefore

* shape the step with a velocity- and acceleration-limited generator (`StepShaper`) whose limits sit
  inside the vehicle's thrust and tilt envelope, and feed its (r, r_dot, r_ddot) to the laws
  (x_7d_dot and x_7d_ddot are exactly the terms E15/E19 restore);
* pass the position loop's (phi_d, theta_d) through a critically damped second-order command filter
  (`CommandFilter`, command-filtered backstepping, Farrell et al. 2009) that supplies x_1d_dot and
  x_1d_ddot for (30)/(35) without differentiating a noisy signal.

`reference="step"` bypasses the shaper (the paper's raw step). Both classes work on floats and arrays.
"""
from __future__ import annotations

from ..ops import SCALAR, wrap_angle


class StepShaper:
    """Per-axis reference (r [m], r_dot [m/s], r_ddot [m/s^2]) that moves toward a target with |r_dot| <= v_max,
    |r_ddot| <= a_max, stopping on the bang-bang braking curve (a 'sqrt controller', as in ArduPilot)."""

    def __init__(self, v_max, a_max, dt, ops=SCALAR, shaped: bool = True):
        self.v_max, self.a_max, self.dt, self.ops, self.shaped = v_max, a_max, dt, ops, shaped
        self.k = 2.0 * a_max / v_max          # linear-region gain [1/s]: the curve meets v_max smoothly
        self.tau = max(2.0 * dt, 0.02)        # velocity-tracking time constant [s]
        self.r = self.v = self.a = 0.0

    def reset(self, r, v=0.0):
        self.r, self.v, self.a = r, v * (1.0 if self.shaped else 0.0), 0.0 * v

    def step(self, target):
        """Advance one tick toward target; returns (r, r_dot, r_ddot) valid for this tick."""
        if not self.shaped:
            self.r, self.v, self.a = target + 0.0 * self.r, 0.0 * self.r, 0.0 * self.r
            return self.r, self.v, self.a
        ops, a_max, k = self.ops, self.a_max, self.k
        e = target - self.r
        ae = ops.fabs(e)
        lin = a_max / (k * k)
        v_sqrt = ops.sqrt(2.0 * a_max * ops.maximum(ae - 0.5 * lin, 0.0))
        v_des = ops.where(ae <= lin, k * ae, v_sqrt)
        v_des = ops.sign(e) * ops.minimum(v_des, self.v_max)
        a = ops.clip((v_des - self.v) / self.tau, -a_max, a_max)
        dt = self.dt
        self.r = self.r + self.v * dt + 0.5 * a * dt * dt
        self.v = self.v + a * dt
        self.a = a
        return self.r, self.v, a


class CommandFilter:
    """Second-order filter r_ddot = wn^2 (c - r) - 2 zeta wn r_dot, giving (r, r_dot, r_ddot)."""

    def __init__(self, wn, zeta, dt, wrap: bool = False, ops=SCALAR):
        self.wn2, self.c2, self.dt, self.wrap, self.ops = wn * wn, 2.0 * zeta * wn, dt, wrap, ops
        self.r = self.v = 0.0

    def reset(self, r, v=0.0):
        self.r, self.v = r, v

    def step(self, command):
        e = command - self.r
        if self.wrap:   # shortest way round for yaw
            e = wrap_angle(e, self.ops)
        a = self.wn2 * e - self.c2 * self.v
        r, v = self.r, self.v
        # semi-implicit Euler: stable for wn*dt < 2 (25 rad/s at 250 Hz: 0.1)
        self.v = v + a * self.dt
        self.r = r + self.v * self.dt
        return r, v, a

