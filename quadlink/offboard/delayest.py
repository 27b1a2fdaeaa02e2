"""The estimate's delay identified in flight (`fly --estimator-latency-ms auto`; issue 14).

An autopilot whose state estimate is older than its message stamps (a slow estimator, a vision pipeline, a relay)
reports at stamp t the vehicle as it was at t - tau. quadlink knows what it sent (the setpoints in the Predictor's
history, each stamped with the vehicle time from which it acts) and the autopilot's response to them (the
Predictor's inner-loop model, `quadlink.offboard.inner.InnerResponse`). A sample tau late is explained by the
setpoints of tau earlier: so the shift that makes the model's response to the setpoints line up with the samples
is the delay.

Every EVAL_EVERY_S of vehicle time the estimator takes the sample about HORIZON_S back as an anchor and, for every
candidate tau on a grid over [0, TAU_MAX_S], propagates the anchor's roll and pitch (angle, rate) per axis with the
Predictor's equations,

    attitude output  w' = ((sp - a) / tau_att - w) / tau_rate,   a' = w
    rates output     w' = (sp - w) / tau_rate,                   a' = w

over [t_anchor - tau, t_now - tau] with the setpoints in force then (explicit Euler, steps <= SUBSTEP_S), and scores
the squared error of the predicted rates against the rates of the sample now (a comparison weighs at most CAP_X
times the mean one). The vertical speed is a second channel, for the steps that do not tilt (a pure climb):

    vz' = F cos(phi) cos(theta) / m - g,   F' = (F_sp - F) / tau_thrust   (the Predictor's thrust, thrust_at)

scored as the variance of its error over the window (a thrust scale the hover estimate has not found yet is a
constant acceleration error: it must not read as a shift). Each channel's curve is divided by its mean over the
candidates before they are added, so neither unit dominates and a channel that shows nothing adds a constant; a
channel whose signal did not move (RMS change over the horizon below MIN_RATE_CHANGE_RAD_S / MIN_VZ_CHANGE_M_S) is
left out. The scores are forgotten with time constant FORGET_S; the estimate is their minimum (refined by a parabola
through its neighbours), taken only while the curve is sharp (a shift of CONTRAST_SHIFT_S costs CONTRAST_MIN more
than the best): else the last accepted estimate is held (from `initial_s`). It is always within [0, TAU_MAX_S],
never NaN. Measured in flight (lockstep, docs/history/flying-real-vehicles-sessions.md §11.31, "Session 18: an
estimator delay found in flight"): the inner-loop model's own mismatch reads as delay too -- PX4's attitude low, ArduPilot's high.

The figure is "the shift that makes the Predictor right" (a vehicle whose response lags the model's reads as late),
which is what the Predictor uses it for (`Predictor.sample_delay_s`).
"""
from __future__ import annotations

import logging
import math
from collections import deque

import numpy as np

from quadlink.core.model import VZ

TAU_MAX_S = 0.2             # the largest delay looked for [s]
TAU_STEP_S = 0.004          # the candidates' grid [s]
HORIZON_S = 0.1             # the anchor is the newest sample at least this old [s, vehicle time]
HORIZON_MAX_S = 0.2         # ... and not older than this (a stall or a sparse link: no comparison)
EVAL_EVERY_S = 0.008        # one comparison per this much vehicle time [s]
SUBSTEP_S = 0.002           # Euler steps of the propagation (the Predictor's STEP_S)
FORGET_S = 30.0             # time constant of the scores' forgetting [s]: a delay that changes is followed in ~tens of s
CAP_X = 3.0                 # a comparison's squared errors count at most this many times the mean comparison's
MIN_WEIGHT = 8.0            # comparisons (forgotten) before an estimate is taken
CONTRAST_SHIFT_S = 0.02     # the sharpness test: the score this far from the minimum ...
CONTRAST_MIN = 0.25         # ... at least this share above the minimum's
MIN_RATE_CHANGE_RAD_S = 0.01  # RMS of the rate change over a horizon below which roll/pitch teach nothing [rad/s]
MIN_VZ_CHANGE_M_S = 0.02    # ... and of the vertical speed's change below which it teaches nothing [m/s]
KEEP_S = HORIZON_MAX_S + 0.05  # samples (anchors) kept this long [s]

_log = logging.getLogger(__name__)


class _Channel:
    """One channel's forgotten scores per candidate delay: squared errors (each comparison capped at CAP_X x the mean
    one: a large manoeuvre the linear model fits worse -- a hard brake, squared errors 100x a cruise's -- would
    otherwise outweigh all the rest), their sum (debias: the variance about a constant error) and the excitation."""

    def __init__(self, k: int, debias: bool, min_change: float):
        self.s2 = np.zeros(k)
        self.s1 = np.zeros(k)
        self.debias = debias
        self.min_change = min_change
        self.level = 0.0          # forgotten sum of the comparisons' mean squared errors
        self.excitation = 0.0     # forgotten sum of the squared changes over the horizon
        self.weight = 0.0

    def add(self, e, change2: float, lam: float) -> None:
        self.weight = lam * self.weight + 1.0
        e2 = e * e
        m = float(np.mean(e2))
        self.level = lam * self.level + m
        f = min(1.0, CAP_X * self.level / self.weight / m) if m > 0.0 else 1.0
        self.s2 *= lam
        self.s2 += e2 * f
        self.s1 *= lam
        self.s1 += e * math.sqrt(f)
        self.excitation = lam * self.excitation + change2

    def excited(self) -> bool:
        return self.weight > 0.0 and math.sqrt(self.excitation / self.weight) >= self.min_change

    def curve(self):
        """The scores over the candidates, divided by their mean (None: nothing to learn from)."""
        if not self.excited():
            return None
        c = self.s2 - self.s1 * self.s1 / self.weight if self.debias else self.s2.copy()
        np.maximum(c, 0.0, out=c)
        m = float(np.mean(c))
        return c / m if m > 0.0 else None


class DelayEstimator:
    def __init__(self, predictor, initial_s: float = 0.0):
        if not (math.isfinite(initial_s) and 0.0 <= initial_s <= TAU_MAX_S):
            raise ValueError(f"initial delay must be in 0..{TAU_MAX_S:g} s, got {initial_s!r}")
        self.pred = predictor
        self.taus = np.arange(0.0, TAU_MAX_S + 1e-9, TAU_STEP_S)
        self._channels()
        self.samples: deque = deque()       # (t [s], phi, p, theta, q, vz) as measured, the last KEEP_S
        self.t_eval = -math.inf
        self.estimate_s = float(initial_s)
        self.n_comparisons = 0
        self.n_accepted = 0
        self.t_first_s: float | None = None  # vehicle time of the first accepted estimate
        self.contrast = 0.0                  # the sharpness of the last curve looked at
        self.lo_s, self.hi_s = math.inf, -math.inf   # range of the accepted estimates
        self._shift_i = max(1, int(round(CONTRAST_SHIFT_S / TAU_STEP_S)))
        predictor.sample_delay_s = self.estimate_s

    def _channels(self) -> None:
        k = len(self.taus)
        self.rp = _Channel(k, False, MIN_RATE_CHANGE_RAD_S)      # roll and pitch rates [rad/s]
        self.vz = _Channel(k, True, MIN_VZ_CHANGE_M_S)           # vertical speed [m/s]
        self.weight = 0.0                   # forgotten number of comparisons

    def reset(self) -> None:
        """Forget the scores and samples (the vehicle clock went back); the estimate is held."""
        self._channels()
        self.samples.clear()
        self.t_eval = -math.inf

    def observe(self, t_s: float, state) -> None:
        """A sample (vehicle time t_s [s], the model 12-list as measured, not propagated) of a vehicle that flies
        our setpoints, in the air."""
        smp = self.samples
        if smp and t_s < smp[-1][0] - 1e-9:
            self.reset()
        if smp and t_s <= smp[-1][0] + 1e-9:
            return
        row = (t_s, state[0], state[1], state[2], state[3], state[VZ])
        if not all(math.isfinite(v) for v in row):
            return
        smp.append(row)
        while t_s - smp[0][0] > KEEP_S:
            smp.popleft()
        if t_s - self.t_eval < EVAL_EVERY_S - 1e-9:
            return
        anchor = None
        for r in reversed(smp):
            if r[0] <= t_s - HORIZON_S + 1e-9:
                anchor = r
                break
        if anchor is None or t_s - anchor[0] > HORIZON_MAX_S:
            return
        errs = self._errors(anchor, row)
        if errs is None:
            return
        lam = math.exp(-(t_s - self.t_eval) / FORGET_S) if math.isfinite(self.t_eval) else 0.0
        self.t_eval = t_s
        self.weight = lam * self.weight + 1.0
        e_p, e_q, e_vz = errs
        # roll and pitch as one channel: both axes' squared errors (an error vector of 2 x the candidates)
        self.rp.add(np.sqrt(e_p * e_p + e_q * e_q), (row[2] - anchor[2]) ** 2 + (row[4] - anchor[4]) ** 2, lam)
        self.vz.add(e_vz, (row[5] - anchor[5]) ** 2, lam)
        self.n_comparisons += 1
        self._update(t_s)

    def _errors(self, anchor, now):
        """The errors of the anchor propagated to `now` for every candidate delay -- roll rate, pitch rate [rad/s],
        vertical speed [m/s] (measured - predicted) -- or None."""
        hist = self.pred.hist
        if not hist:
            return None
        t_lo = anchor[0] - TAU_MAX_S - 0.01
        recent = []
        for h in reversed(hist):            # newest first, back to just before t_lo
            recent.append(h)
            if h[0] <= t_lo:
                break
        recent.reverse()
        ht = np.fromiter((h[0] for h in recent), float, len(recent))
        sp_a = np.fromiter((h[1][0] for h in recent), float, len(recent))
        sp_b = np.fromiter((h[1][1] for h in recent), float, len(recent))
        if not (np.all(np.isfinite(sp_a)) and np.all(np.isfinite(sp_b))):
            return None
        r = self.pred.resp
        ta, tr = r.tau_att_s, r.tau_rate_s
        span = now[0] - anchor[0]
        n = max(1, int(math.ceil(span / SUBSTEP_S - 1e-9)))
        h = span / n
        # the Euler steps x <- A x + B u of (angle, rate) are linear: the rate after n steps is the free response of
        # the anchor plus sum_s g_s u_s, g_s = [0 1] A^(n-1-s) B -- one weight vector for every candidate, the inputs
        # gathered at each candidate's step times (the same arithmetic as stepping, without a Python loop per step)
        if self.pred.rates:
            a11, a12, a21, a22, b2 = 1.0, h, 0.0, 1.0 - h / tr, h / tr
        else:
            a11, a12, a21, a22, b2 = 1.0, h, -h / (ta * tr), 1.0 - h / tr, h / (ta * tr)
        g = np.empty(n)
        v1, v2 = 0.0, b2                      # A^k B
        for k in range(n):
            g[n - 1 - k] = v2
            v1, v2 = a11 * v1 + a12 * v2, a21 * v1 + a22 * v2
        free = []
        for x1, x2 in ((anchor[1], anchor[2]), (anchor[3], anchor[4])):
            for _ in range(n):
                x1, x2 = a11 * x1 + a12 * x2, a21 * x1 + a22 * x2
            free.append(x2)
        times = (anchor[0] + 1e-9) - self.taus[None, :] + h * np.arange(n)[:, None]       # (n, candidates)
        i = np.searchsorted(ht, times, side="right") - 1
        np.clip(i, 0, len(ht) - 1, out=i)
        w1 = free[0] + g @ sp_a[i]
        w2 = free[1] + g @ sp_b[i]
        e_vz = now[5] - anchor[5] - self._climb(recent, ht, anchor, now)
        errs = (now[2] - w1, now[4] - w2, e_vz)
        return errs if all(np.all(np.isfinite(e)) for e in errs) else None

    def _climb(self, recent, ht, anchor, now):
        """The vertical speed gained [m/s] over [t_anchor - tau, t_now - tau] for every candidate tau: the thrust
        through the motor lag from the setpoints sent (exact for piecewise-constant setpoints, from the Predictor's
        thrust_at at the grid's start), tilted by the anchor's attitude, less gravity; integrated on a SUBSTEP_S grid."""
        pred = self.pred
        tt = pred.resp.tau_thrust_s
        t0 = anchor[0] - TAU_MAX_S
        n = max(2, int(math.ceil((now[0] - t0) / SUBSTEP_S)) + 1)
        tg = t0 + SUBSTEP_S * np.arange(n)
        thr = np.fromiter((h[2] for h in recent), float, len(recent))
        u = thr[np.clip(np.searchsorted(ht, tg + 1e-9, side="right") - 1, 0, len(ht) - 1)]
        a = math.exp(-SUBSTEP_S / tt) if tt > 0.0 else 0.0
        if a >= 0.5:                          # f_j = a f_(j-1) + (1 - a) u_(j-1), summed in closed form
            f0 = pred.thrust_at(t0)
            f0 = f0 if math.isfinite(f0) else float(u[0])
            p = a ** np.arange(n)
            f = p * (f0 + (1.0 - a) * np.concatenate(([0.0], np.cumsum(u[:-1] / p[1:]))))
        else:                                 # a lag under 3 ms: the setpoint itself
            f = u
        az = f * (math.cos(anchor[1]) * math.cos(anchor[3]) / pred.m) - pred.g
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (az[1:] + az[:-1]) * SUBSTEP_S)))
        return np.interp(now[0] - self.taus, tg, cum) - np.interp(anchor[0] - self.taus, tg, cum)

    def _update(self, t_s: float) -> None:
        if self.weight < MIN_WEIGHT:
            return
        curves = [c for c in (self.rp.curve(), self.vz.curve()) if c is not None]
        if not curves:
            self.contrast = 0.0
            return
        c = curves[0] if len(curves) == 1 else curves[0] + curves[1]
        i = int(np.argmin(c))
        jmin = float(c[i])
        s = self._shift_i
        nb = [float(c[j]) for j in (i - s, i + s) if 0 <= j < len(c)]
        self.contrast = (min(nb) - jmin) / max(jmin, 1e-12)
        if self.contrast < CONTRAST_MIN:
            return
        tau = float(self.taus[i])
        if 0 < i < len(c) - 1:                     # the parabola through the minimum and its neighbours
            den = c[i - 1] - 2.0 * c[i] + c[i + 1]
            if den > 0.0:
                tau += TAU_STEP_S * max(-0.5, min(0.5, 0.5 * float(c[i - 1] - c[i + 1]) / float(den)))
        tau = min(max(tau, 0.0), TAU_MAX_S)
        if not math.isfinite(tau):
            return
        if abs(tau - self.estimate_s) >= 0.001:
            _log.debug("estimator latency %.1f ms at t=%.3f s (sharpness %.2f, %d comparisons)",
                       tau * 1e3, t_s, self.contrast, self.n_comparisons)
        self.estimate_s = tau
        self.pred.sample_delay_s = tau
        self.n_accepted += 1
        if self.t_first_s is None:
            self.t_first_s = t_s
        self.lo_s, self.hi_s = min(self.lo_s, tau), max(self.hi_s, tau)

    def as_dict(self) -> dict:
        acc = self.n_accepted > 0
        return {"mode": "auto", "estimate_s": self.estimate_s, "comparisons": self.n_comparisons,
                "accepted": self.n_accepted, "first_accepted_t_s": self.t_first_s,
                "accepted_range_s": [self.lo_s, self.hi_s] if acc else None, "last_sharpness": self.contrast}
