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
times the mean one). The scores are forgotten with time constant FORGET_S; the estimate is their minimum (refined by a parabola through its neighbours), taken only while
the cost curve is sharp (the vehicle is excited enough that a shift of CONTRAST_SHIFT_S costs CONTRAST_MIN more than
the best): else the last accepted estimate is held (from `initial_s`). It is always within [0, TAU_MAX_S], never NaN.

A delay the model cannot tell from its own error (a vehicle whose response lags the model's) reads as delay too:
the figure is "the shift that makes the Predictor right", which is what the Predictor uses it for
(`Predictor.sample_delay_s`).
"""
from __future__ import annotations

import logging
import math
from collections import deque

import numpy as np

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
MIN_RATE_CHANGE_RAD_S = 0.01  # RMS of the rate change over a horizon below which nothing is learned [rad/s]
KEEP_S = HORIZON_MAX_S + 0.05  # samples (anchors) kept this long [s]

_log = logging.getLogger(__name__)


class DelayEstimator:
    def __init__(self, predictor, initial_s: float = 0.0):
        if not (math.isfinite(initial_s) and 0.0 <= initial_s <= TAU_MAX_S):
            raise ValueError(f"initial delay must be in 0..{TAU_MAX_S:g} s, got {initial_s!r}")
        self.pred = predictor
        self.taus = np.arange(0.0, TAU_MAX_S + 1e-9, TAU_STEP_S)
        self.cost = np.zeros(len(self.taus))
        self.weight = 0.0                   # forgotten number of comparisons in self.cost
        self.level = 0.0                    # forgotten sum of the comparisons' mean squared errors [rad^2/s^2]
        self.excitation = 0.0               # forgotten sum of squared rate changes over the horizon [rad^2/s^2]
        self.samples: deque = deque()       # (t [s], phi, p, theta, q) as measured, the last KEEP_S
        self.t_eval = -math.inf
        self.estimate_s = float(initial_s)
        self.n_comparisons = 0
        self.n_accepted = 0
        self.t_first_s: float | None = None  # vehicle time of the first accepted estimate
        self.contrast = 0.0                  # the sharpness of the last curve looked at
        self.lo_s, self.hi_s = math.inf, -math.inf   # range of the accepted estimates
        self._shift_i = max(1, int(round(CONTRAST_SHIFT_S / TAU_STEP_S)))
        predictor.sample_delay_s = self.estimate_s

    def reset(self) -> None:
        """Forget the scores and samples (the vehicle clock went back); the estimate is held."""
        self.cost[:] = 0.0
        self.weight = self.excitation = self.level = 0.0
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
        row = (t_s, state[0], state[1], state[2], state[3])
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
        e2 = self._errors(anchor, row)
        if e2 is None:
            return
        lam = math.exp(-(t_s - self.t_eval) / FORGET_S) if math.isfinite(self.t_eval) else 0.0
        self.t_eval = t_s
        self.weight = lam * self.weight + 1.0
        self.cost *= lam
        # a comparison weighs at most CAP_X x the mean one: a large manoeuvre the linear model fits worse (a hard
        # brake; squared errors 100x a cruise's) would otherwise outweigh all the rest
        m = float(np.mean(e2))
        self.level = lam * self.level + m
        cap = CAP_X * self.level / self.weight if self.weight > 0.0 else m
        self.cost += e2 * (min(1.0, cap / m) if m > 0.0 else 1.0)
        dw2 = (row[2] - anchor[2]) ** 2 + (row[4] - anchor[4]) ** 2
        self.excitation = lam * self.excitation + dw2
        self.n_comparisons += 1
        self._update(t_s)

    def _errors(self, anchor, now):
        """Squared rate errors [rad^2/s^2] of the anchor propagated to `now` for every candidate delay, or None."""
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
        rates = self.pred.rates
        span = now[0] - anchor[0]
        n = max(1, int(math.ceil(span / SUBSTEP_S - 1e-9)))
        h = span / n
        k = len(self.taus)
        a1 = np.full(k, anchor[1])
        w1 = np.full(k, anchor[2])
        a2 = np.full(k, anchor[3])
        w2 = np.full(k, anchor[4])
        t = anchor[0] - self.taus
        last = len(ht) - 1
        for _ in range(n):
            i = np.searchsorted(ht, t + 1e-9, side="right") - 1
            np.clip(i, 0, last, out=i)
            u1, u2 = sp_a[i], sp_b[i]
            if rates:
                d1 = (u1 - w1) / tr
                d2 = (u2 - w2) / tr
            else:
                d1 = ((u1 - a1) / ta - w1) / tr
                d2 = ((u2 - a2) / ta - w2) / tr
            a1 += w1 * h
            a2 += w2 * h
            w1 += d1 * h
            w2 += d2 * h
            t += h
        e2 = (now[2] - w1) ** 2 + (now[4] - w2) ** 2
        return e2 if np.all(np.isfinite(e2)) else None

    def _update(self, t_s: float) -> None:
        c = self.cost
        if self.weight < MIN_WEIGHT:
            return
        if math.sqrt(self.excitation / self.weight) < MIN_RATE_CHANGE_RAD_S:
            self.contrast = 0.0
            return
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
