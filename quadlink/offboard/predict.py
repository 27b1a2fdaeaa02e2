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
THRUST_MEMORY_TAUS = 5.0      # thrust_at starts this many thrust lags back (e^-5: 0.7 % of the older setpoints)


class Predictor:
    def __init__(self, response, mass_kg: float, gravity_m_s2: float, output: str, sample_delay_s: float = 0.0):
        self.resp = response
        # a sample is valid this long before its stamp (fly --estimator-latency-ms: an estimate published late) [s]
        self.sample_delay_s = sample_delay_s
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

    def thrust_at(self, t_s: float) -> float:
        """The collective thrust [N] the vehicle produces at vehicle time t_s: the recorded setpoints through the
        first-order thrust lag tau_thrust, exactly (piecewise-constant input: f <- u + (f - u) exp(-dt / tau) per
        setpoint), from THRUST_MEMORY_TAUS lags back. It used to be the setpoint in force at t_s - tau, one sample of
        the history: a command that alternates tick to tick then comes back into the prediction as it is, and over a
        round trip of 40 ms the loop through the predictor was unstable at the z slope of robust_inner (92 /s; a
        closed loop through this class with the plant delayed: tests/test_offboard_timing.py)."""
        h = self.hist
        tau = self.resp.tau_thrust_s
        if not h:
            return math.nan
        if not tau > 0.0:
            return self._command_at(t_s)[2]
        t0 = t_s - THRUST_MEMORY_TAUS * tau
        i = len(h) - 1
        while i > 0 and h[i][0] > t0 + 1e-9:            # the setpoint in force at t0
            i -= 1
        f, t = h[i][2], t0
        for j in range(i + 1, len(h)):
            t_next = h[j][0]
            if t_next > t_s + 1e-9:
                break
            if t_next > t:
                u = h[j - 1][2]
                f = u + (f - u) * math.exp(-(t_next - t) / tau)
                t = t_next
        u = self._command_at(t_s)[2]
        return u + (f - u) * math.exp(-(t_s - t) / tau) if t_s > t else f

    def at_stamp(self, state, t_s: float, out, flown: bool = True):
        """`out`, written with the state at its stamp t_s: `state` propagated over sample_delay_s (a lockstep frame
        is acted on at its own time, so only the estimate's delay is made up)."""
        self.propagate(state, t_s, t_s, out, flown)
        return out

    def propagate(self, state, t_s: float, t_to: float, out, flown: bool = True) -> float:
        """Write into `out` the state at t_to predicted from `state` at t_s; returns the horizon used [s].

        flown=False: the vehicle is not flying our setpoints (before it is in our offboard mode, in its own hold or
        landing mode): it coasts, position and angles advanced at the measured velocities and rates. Propagated
        with setpoints it does not fly, the prediction fed each tick's command back into the next one (a resumed
        controller streaming beside AUTO.LOITER over a 40 ms each-way link: thrust steps up to 0.16 per tick)."""
        t_s -= self.sample_delay_s
        horizon = t_to - t_s
        if horizon <= 1e-6 or not self.hist:
            out[:] = state
            self.last_horizon_s = 0.0
            return 0.0
        horizon = min(horizon, MAX_HORIZON_S)
        if not flown:
            x = list(state)
            x[X] += x[VX] * horizon
            x[Y] += x[VY] * horizon
            x[Z] += x[VZ] * horizon
            x[PHI] += x[1] * horizon
            x[THETA] += x[3] * horizon
            x[PSI] = wrap_angle(x[PSI] + x[5] * horizon)
            out[:] = x
            self.last_horizon_s = horizon
            return horizon
        r = self.resp
        n = max(1, int(math.ceil(horizon / STEP_S)))
        h = horizon / n
        x = list(state)
        t = t_s
        f = self.thrust_at(t_s)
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
