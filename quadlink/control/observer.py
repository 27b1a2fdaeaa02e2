"""Disturbance estimates for the robust laws: extended-state observers on the measured velocities and rates.

One loop is y'' = a + d: a is the acceleration the controller believes it applied (from the command it
sent and the measured attitude), d the matched disturbance. The extended state (y', d) is observed from
the measured y' (velocity, or body rate) with the discrete prediction-form observer

    innovation  r_k = y'_k - yhat_k
    d_{k+1}     = d_k + l2 r_k                               (d_hat, used by the control of tick k)
    yhat_{k+1}  = yhat_k + dt (a_k + d_k) + l1 r_k

whose error (y' - yhat, d - d_hat) evolves for a constant d by [[1 - l1, dt], [-l2, 1]]. Placing both
eigenvalues at p = exp(-omega dt) (the continuous double pole -omega, exactly, per tick) gives
    l1 = 2 (1 - p),    l2 = (1 - p)^2 / dt,
and the estimate error of a constant disturbance d0 (from yhat_0 = y'_0, d_hat_0 = 0) after k corrections is
    d - d_hat_k = d0 p^(k-1) (p + k (1 - p)),  i.e. ~ d0 (1 + omega t) e^(-omega t)   (tests/test_laws.py).

Vertical: mass, thrust curve, hover throttle and battery errors scale the thrust, so z is observed as a
*thrust scale* kappa in v_z' = kappa F - g, F = U1 cos(phi) cos(theta) / m (believed), with the gain l2/g on
kappa (the same double pole at F = g, i.e. near hover); kappa_hat divides U1 and scales the envelope the
reference may use. Horizontal: v' = kappa_hat f_b + d (f_b the believed horizontal specific thrust), d the
wind drag. Attitude: p' = v + d per body axis (v the law's angular acceleration). Floats or (N,) arrays.

kappa is identifiable only while the thrust believed applied is what the rotors give. Near U1 = 0 they give what
the roll/pitch torques make an attitude-priority mixer keep (or an autopilot's idle): with U1 = 0 believed the
innovation is that thrust, not a thrust-scale error, and the update integrates it (issue 10, 123#623: kappa_hat
1.36 -> 2.0, its clamp, in 0.14 s at U1 = 0 with the rotors at 3-6 N). With observer_kappa_min_thrust_fraction
c > 0 the kappa update is skipped on ticks whose believed vertical thrust kappa_hat F was below c g (the velocity
estimate still follows by l1); 0 = off, bit for bit.
"""
from __future__ import annotations

import math

from quadlink.core.ops import SCALAR

KAPPA_MIN, KAPPA_MAX = 0.5, 2.0        # thrust-scale estimate clamp (T/W 2 believed: 1.0 .. 4.0 real)


def observer_gains(omega, dt: float):
    """(l1, l2) for the double pole exp(-omega dt); omega = 0 gives (0, 0): the observer is off."""
    if isinstance(omega, (int, float)):
        p = math.exp(-omega * dt)
    else:
        import numpy as np                 # arrays only (batch): numpy costs every process ~50 ms to import
        p = np.exp(-np.asarray(omega) * dt)
    return 2.0 * (1.0 - p), (1.0 - p) * (1.0 - p) / dt


class ESO:
    """One axis: y'' = a + d observed from y' (see the module docstring). d_hat clamped to +-d_max."""

    def __init__(self, omega, dt: float, d_max, ops=SCALAR):
        self.l1, self.l2 = observer_gains(omega, dt)
        self.dt, self.d_max, self.ops = dt, d_max, ops
        self.reset(0.0)

    def reset(self, rate):
        self.y_hat = rate
        self.d = 0.0 * rate
        self._pred = rate

    def correct(self, rate):
        """Innovation with the measured rate of this tick; returns d_hat for this tick's control."""
        r = rate - self.y_hat
        d_old = self.d
        self.d = self.ops.clip(d_old + self.l2 * r, -self.d_max, self.d_max)
        self._pred = self.y_hat + self.l1 * r + self.dt * d_old
        return self.d

    def predict(self, accel):
        """Propagate with the acceleration believed applied over the coming tick."""
        self.y_hat = self._pred + self.dt * accel


class ThrustScaleObserver:
    """v_z' = kappa F - g observed from v_z: kappa_hat (1 = the model's thrust is right)."""

    def __init__(self, omega, dt: float, gravity, ops=SCALAR, min_thrust_fraction=0.0):
        self.l1, l2 = observer_gains(omega, dt)
        self.l2g = l2 / gravity
        self.dt, self.g, self.ops = dt, gravity, ops
        c = min_thrust_fraction                 # learn only at kappa_hat F >= c g (None: always, as before)
        self.f_learn = None if isinstance(c, (int, float)) and c == 0.0 else c * gravity
        self.reset(0.0)

    def reset(self, vz):
        self.y_hat = vz
        self.kappa = 1.0 + 0.0 * vz
        self._pred = vz
        self._kappa_old = self.kappa
        self._f = self.g + 0.0 * vz             # believed vertical thrust of the last prediction [m/s^2]

    def correct(self, vz):
        r = vz - self.y_hat
        self._kappa_old = k = self.kappa
        self.kappa = self.ops.clip(k + self.l2g * r, KAPPA_MIN, KAPPA_MAX)
        fl = self.f_learn
        if fl is not None:                      # the tick this innovation measures was below the band: no update
            self.kappa = self.ops.where((fl > 0.0) & (self._f < fl), k, self.kappa)
        self._pred = self.y_hat + self.l1 * r
        return self.kappa

    def predict(self, f_vertical):
        """f_vertical: believed vertical specific thrust U1 cos(phi) cos(theta) / m applied over the tick."""
        self._f = self._kappa_old * f_vertical
        self.y_hat = self._pred + self.dt * (self._f - self.g)


class TranslationalObserver:
    """Thrust scale (z) and horizontal disturbances (x, y) of the position loop."""

    def __init__(self, gains, dt: float, gravity, mass, ops=SCALAR):
        g = gains
        self.ops, self.inv_m = ops, 1.0 / mass
        self.z = ThrustScaleObserver(g.observer_z_rad_s, dt, gravity, ops, g.observer_kappa_min_thrust_fraction)
        self.x = ESO(g.observer_xy_rad_s, dt, g.disturbance_max_xy_m_s2, ops)
        self.y = ESO(g.observer_xy_rad_s, dt, g.disturbance_max_xy_m_s2, ops)
        self.kappa, self.dx, self.dy = 1.0, 0.0, 0.0

    def reset(self, state):
        self.z.reset(state[7])
        self.x.reset(state[9])
        self.y.reset(state[11])
        self.kappa, self.dx, self.dy = self.z.kappa, self.x.d, self.y.d

    def correct(self, state):
        """Measured velocities of this tick -> (kappa_hat, d_x, d_y)."""
        self.kappa = self.z.correct(state[7])
        self.dx = self.x.correct(state[9])
        self.dy = self.y.correct(state[11])
        return self.kappa, self.dx, self.dy

    def predict(self, state, u1):
        """u1 [N] sent this tick, with the measured attitude of this tick (eq 21 rows 8, 10, 12)."""
        ops = self.ops
        phi, th, psi = state[0], state[2], state[4]
        f = u1 * self.inv_m
        sphi, cphi, sth, cth = ops.sin(phi), ops.cos(phi), ops.sin(th), ops.cos(th)
        spsi, cpsi = ops.sin(psi), ops.cos(psi)
        cf, sf = cphi * f, sphi * f
        self.z.predict(cf * cth)
        k = self.z._kappa_old
        self.x.predict(k * (cf * sth * cpsi + sf * spsi))
        self.y.predict(k * (cf * sth * spsi - sf * cpsi))


class AttitudeObserver:
    """p' = v + d (roll, pitch, yaw) from the measured body rates; v = the law's angular acceleration."""

    def __init__(self, gains, dt: float, ops=SCALAR):
        w, dm = gains.observer_att_rad_s, gains.disturbance_max_att_rad_s2
        self.axes = (ESO(w, dt, dm, ops), ESO(w, dt, dm, ops), ESO(w, dt, dm, ops))
        self.d = (0.0, 0.0, 0.0)

    def reset(self, state):
        for o, i in zip(self.axes, (1, 3, 5)):
            o.reset(state[i])
        self.d = (0.0, 0.0, 0.0)

    def correct(self, state):
        a = self.axes
        self.d = (a[0].correct(state[1]), a[1].correct(state[3]), a[2].correct(state[5]))
        return self.d

    def predict(self, v2, v4, v6):
        a = self.axes
        a[0].predict(v2)
        a[1].predict(v4)
        a[2].predict(v6)
