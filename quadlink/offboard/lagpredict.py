"""The x/y feedback on the state predicted over the autopilot's inner-loop lag (a Smith-predictor-style
feedback; issue 14, small steps; `quadlink fly --xy-predictor SIGMA`, 0 = off, the default).

Without it (offboard/inner.py) the outer loop models what sits between its command and the vehicle's
horizontal acceleration as a pure delay L (quadlink's attitude command filter + the autopilot's response,
`LaggedReference.lag_s`): the feedback compares the vehicle with the reference of L ago, the reference
acceleration is fed forward undelayed, and because the feedback itself acts through L its gains are cut
to keep a phase margin (`bandwidth_scale`, sigma 0.86 on PX4's attitude output: the slow terminal pole
-sigma alpha = -1.29 /s).

With it, the feedback acts on the state the commands already sent will have made L from now. Per axis,
with a(s) the horizontal acceleration commanded at s (it reaches the vehicle at s + L) and x, v measured now:

    x_p = x + v L + integral_{t-L}^{t} (t - s) a(s) ds,      v_p = v + integral_{t-L}^{t} a(s) ds

(exact for a double integrator behind a pure delay L: x_p(t) = x(t + L)), and the error is taken against the
*undelayed* reference, e = r(t) - x_p, e' = r'(t) - v_p. Then e'' = -(kd e' + kp e): the loop no longer has
the delay in its phase, and its gains need not be cut (sigma = the switch's value, 1 = the gains as designed).
The commands are held piecewise constant between the ticks that sent them (a freeze of quadlink holds the
last one, as the autopilot does); a(s) is the command's thrust acceleration plus the observer's disturbance
estimate (the vehicle's acceleration, observer.py's model).

`PredictedReference` realises it without touching the law: it wraps the x/y LaggedReference and returns
r~ = r(t) - (x_p - x), v~ = r'(t) - (v_p - v), so the law's own e = r~ - x, s = v - v~ - alpha e are the
predicted ones. The log's xr / yr then hold r~ (not the plan). The real inner loop is a low-pass rather
than a delay; the mismatch is what the flights measure (docs/flying-real-vehicles.md, session 14).
"""
from __future__ import annotations

import dataclasses
import math
from collections import deque

HISTORY = 1024                # commands kept (4 s at 250 Hz; only the last L is read)


class XYLagPredictor:
    """Commands sent (time stamped, vehicle time) -> the predicted displacement over horizon_s."""

    def __init__(self, horizon_s: float):
        if not (math.isfinite(horizon_s) and 0.0 <= horizon_s <= 2.0):
            raise ValueError(f"horizon_s must be in [0, 2] s, got {horizon_s!r}")
        self.horizon_s = horizon_s
        self.hist: deque = deque(maxlen=HISTORY)      # (t_from [s], ax, ay [m/s^2])
        self.t = None                                  # the time and state of this tick (observe)
        self.state = None

    def record(self, t_from_s: float, ax_m_s2: float, ay_m_s2: float) -> None:
        """The horizontal acceleration commanded from vehicle time t_from_s on (world frame, paper axes)."""
        h = self.hist
        if h and t_from_s < h[-1][0]:
            h.clear()                                  # the vehicle clock went back
        h.append((t_from_s, ax_m_s2, ay_m_s2))

    def observe(self, t_s: float, state) -> None:
        """This tick's time and (measured or latency-propagated) state, read by the next shift()."""
        self.t, self.state = t_s, state

    def displacement(self, t_s: float):
        """(dx, dvx, dy, dvy): integral_{t-H}^{t} (t - s) a(s) ds and integral_{t-H}^{t} a(s) ds per axis, the
        commands held piecewise constant; before the first command the first one is taken as in force."""
        H = self.horizon_s
        h = self.hist
        dx = dvx = dy = dvy = 0.0
        if H <= 0.0 or not h:
            return dx, dvx, dy, dvy
        lo = t_s - H
        end = t_s
        for i in range(len(h) - 1, -1, -1):           # newest first
            t0, ax, ay = h[i]
            s0 = lo if i == 0 else max(t0, lo)
            if end > s0:
                # integral_{s0}^{end} (t - s) ds = ((t - s0)^2 - (t - end)^2) / 2
                w = 0.5 * ((t_s - s0) ** 2 - (t_s - end) ** 2)
                dx += ax * w
                dy += ay * w
                dvx += ax * (end - s0)
                dvy += ay * (end - s0)
            end = min(end, t0)
            if t0 <= lo:
                break
        return dx, dvx, dy, dvy

    def shift(self):
        """(x_p - x, v_p - v) per axis at the observed tick: (sx, svx, sy, svy)."""
        if self.t is None:
            return 0.0, 0.0, 0.0, 0.0
        H, st = self.horizon_s, self.state
        dx, dvx, dy, dvy = self.displacement(self.t)
        return st[9] * H + dx, dvx, st[11] * H + dy, dvy


def thrust_accel(phi_c: float, theta_c: float, psi: float, f_m_s2: float):
    """World (paper frame) horizontal acceleration of a thrust f_m_s2 [m/s^2] along the body z axis of the
    attitude (phi_c, theta_c, psi) [rad] (quadlink.core.model's rows 10, 12; predict.py)."""
    sphi, cphi = math.sin(phi_c), math.cos(phi_c)
    sth = math.sin(theta_c)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    return (cphi * sth * cpsi + sphi * spsi) * f_m_s2, (cphi * sth * spsi - sphi * cpsi) * f_m_s2


class PredictedReference:
    """Wraps the x/y LaggedReference (offboard/inner.py): step() returns (r~, v~, a) per axis, r~ = the undelayed
    reference minus the predicted displacement (module docstring); every other attribute is the wrapped one's."""

    def __init__(self, lagged, predictor: XYLagPredictor):
        self.__dict__["_s"] = lagged
        self.__dict__["predictor"] = predictor

    def __getattr__(self, name):
        return getattr(self.__dict__["_s"], name)

    def __setattr__(self, name, value):
        setattr(self.__dict__["_s"], name, value)

    def stages(self):
        """The wrapped LaggedReference's stages (offboard/preroll.py reads them through the type)."""
        return self._s.stages()

    def reset(self, *a):
        self._s.reset(*a)

    def step(self, *a):
        out = self._s.step(*a)
        rx, vx, ry, vy = self._s.lead_xy                 # this tick's undelayed reference
        sx, svx, sy, svy = self.predictor.shift()
        return rx - sx, vx - svx, out[2], ry - sy, vy - svy, out[5]


def install(ctl, gains, adaptation, sigma: float):
    """Put the predictor on the SMC cascade `ctl` that inner.adapt_outer_loop has adapted (its x/y shaper a
    LaggedReference): horizon = that reference's lag, the x/y gains = `gains`' alpha_xy and k_xy x sigma in place
    of the phase-margin cut. Returns the Adaptation with xy_gain_scale = sigma."""
    if not (math.isfinite(sigma) and sigma > 0.0):
        raise ValueError(f"sigma must be a finite number > 0, got {sigma!r}")
    ctl.shape_xy = PredictedReference(ctl.shape_xy, XYLagPredictor(ctl.shape_xy.lag_s))
    ctl.gains = ctl.gains.replace(alpha_xy_1_s=gains.alpha_xy_1_s * sigma,
                                  k_linear_xy_1_s=gains.k_linear_xy_1_s * sigma)
    return dataclasses.replace(adaptation, xy_gain_scale=sigma)


def record_accel(pred: XYLagPredictor, t_s: float, ctl, state, f_m_s2: float, obs, level: bool) -> None:
    """Record this tick's commanded horizontal acceleration: the position loop's attitude command (before
    quadlink's command filter: the filter is part of the lag) at the thrust sent, f_m_s2 [m/s^2] (x the observer's
    thrust scale), in the heading the loop measured, plus the observer's disturbance estimate; 0 while the
    vehicle is held level on the ground (liftoff.py)."""
    if level:
        pred.record(t_s, 0.0, 0.0)
        return
    phi_c, th_c = ctl.attitude_cmd[0], ctl.attitude_cmd[1]
    ax, ay = thrust_accel(phi_c, th_c, state[4], f_m_s2)
    if obs is not None:
        ax, ay = ax + obs.dx, ay + obs.dy
    pred.record(t_s, ax, ay)
