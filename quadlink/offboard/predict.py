"""Latency compensation: the freshest telemetry sample, propagated to the time the next setpoint takes effect
with the model and the setpoints already sent (issue 14 item 3).

The sample describes the vehicle at its time stamp t_s; the setpoint computed now reaches the vehicle's
controller at t_now + (one-way uplink delay). In between the vehicle flew on the setpoints we sent before,
through its own inner loop. `Predictor.propagate` integrates, in the paper frame (z up):

    attitude output  angle'' = ((angle_sp - angle) / tau_att - angle') / tau_rate   (per axis; yaw wrapped)
    rates output     angle'' = (rate_sp - angle') / tau_rate
    thrust           F' = (F_sp - F) / tau_thrust,  F_sp = the collective thrust [N] the setpoint asks for
    translation      the paper model's rows (quadlink.core.model._eq21 equivalents: R e3 F / m - g)

with the time constants of the autopilot's response (`quadlink.offboard.inner.InnerResponse`), explicit Euler
steps of <= 2 ms. The setpoints are kept in a short history stamped with the vehicle time from which each one
acts. A zero horizon (lockstep: the vehicle waits for us) returns the sample unchanged, bit for bit.
"""
from __future__ import annotations

import math
from collections import deque

from quadlink.core.model import PHI, PSI, THETA, VX, VY, VZ, X, Y, Z
from quadlink.core.ops import wrap_angle

STEP_S = 0.002
MAX_HORIZON_S = 0.25          # never extrapolate further than this (a longer gap is a stall: measure instead)
HISTORY = 512


class Predictor:
    def __init__(self, response, mass_kg: float, gravity_m_s2: float, output: str):
        self.resp = response
        self.m, self.g = mass_kg, gravity_m_s2
        self.rates = output == "rates"
        self.hist: deque = deque(maxlen=HISTORY)     # (t_from [s], (a1, a2, a3), thrust_N)
        self.last_horizon_s = 0.0

    def clear(self) -> None:
        self.hist.clear()

    def record(self, t_from_s: float, sp3, thrust_N: float) -> None:
        """A setpoint that acts from vehicle time t_from_s: attitude (phi, theta, psi) [rad] or body rates
        (p, q, r) [rad/s], paper frame, and the collective thrust [N] it asks for."""
        h = self.hist
        if h and t_from_s < h[-1][0]:
            h.clear()                                   # the vehicle clock went back
        h.append((t_from_s, tuple(sp3), thrust_N))

    def _command_at(self, t: float):
        """The setpoint in force at vehicle time t (the last one recorded at or before t)."""
        h = self.hist
        for i in range(len(h) - 1, -1, -1):
            if h[i][0] <= t + 1e-9:
                return h[i]
        return h[0] if h else None

    def propagate(self, state, t_s: float, t_to: float, out) -> float:
        """Write into `out` the state at t_to predicted from `state` at t_s; returns the horizon used [s]."""
        horizon = t_to - t_s
        if horizon <= 1e-6 or not self.hist:
            out[:] = state
            self.last_horizon_s = 0.0
            return 0.0
        horizon = min(horizon, MAX_HORIZON_S)
        r = self.resp
        n = max(1, int(math.ceil(horizon / STEP_S)))
        h = horizon / n
        x = list(state)
        t = t_s
        c0 = self._command_at(t_s - r.tau_thrust_s)
        f = c0[2]
        m_inv, g = 1.0 / self.m, self.g
        ta, tr, ty, tt = r.tau_att_s, r.tau_rate_s, r.tau_yaw_s, r.tau_thrust_s
        rates = self.rates
        for _ in range(n):
            c = self._command_at(t)
            sp, f_sp = c[1], c[2]
            phi, p, th, q, psi, rr = x[0], x[1], x[2], x[3], x[4], x[5]
            if rates:
                dp, dq, dr = (sp[0] - p) / tr, (sp[1] - q) / tr, (sp[2] - rr) / tr
            else:
                dp = ((sp[0] - phi) / ta - p) / tr
                dq = ((sp[1] - th) / ta - q) / tr
                dr = (wrap_angle(sp[2] - psi) / ty - rr) / tr
            f += (f_sp - f) * (h / tt) if tt > h else (f_sp - f)
            sphi, cphi = math.sin(phi), math.cos(phi)
            sth, cth = math.sin(th), math.cos(th)
            spsi, cpsi = math.sin(psi), math.cos(psi)
            fm = f * m_inv
            ax = (cphi * sth * cpsi + sphi * spsi) * fm
            ay = (cphi * sth * spsi - sphi * cpsi) * fm
            az = cphi * cth * fm - g
            x[X] += x[VX] * h + 0.5 * ax * h * h
            x[Y] += x[VY] * h + 0.5 * ay * h * h
            x[Z] += x[VZ] * h + 0.5 * az * h * h
            x[VX] += ax * h
            x[VY] += ay * h
            x[VZ] += az * h
            x[PHI] += p * h
            x[THETA] += q * h
            x[PSI] = wrap_angle(psi + rr * h)
            x[1] += dp * h
            x[3] += dq * h
            x[5] += dr * h
            t += h
        out[:] = x
        self.last_horizon_s = horizon
        return horizon
