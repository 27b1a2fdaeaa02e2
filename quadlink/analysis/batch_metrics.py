"""Streaming, vectorised step metrics and chattering figures for the batch engine (O(N) memory).

The batch loop cannot keep N x samples logs for N = 10^4..10^6 vehicles, so the metrics are updated once
per control tick from the current sample. Definitions (the same as quadlink.analysis.metrics, which computes them
from a full log; tests/test_batch_metrics.py checks the two agree):

* normalised response y = (p - p0) / (p_target - p0) per axis;
* rise time: from the first time y reaches 0.1 to the first time it reaches 0.9 (10-90 %), each crossing
  linearly interpolated between samples; NaN if 0.9 is never reached;
* peak overshoot: 100 * max(0, max y - 1) [%];
* settling time: the time of the last entry into the band |y - 1| <= band (2 %), linearly interpolated,
  if the response stays in the band to the end; NaN if the last sample is outside the band;
* chattering: sign changes per second of each sliding variable (s2, s4, s6, s8, s_x, s_y; exact zeros
  skipped) and the RMS of
  dU/dt of the delivered inputs U1..U4 (finite differences at the control rate).
"""
from __future__ import annotations

import numpy as np


class StepStream:
    """Step metrics of one axis for N vehicles, one sample per tick (tick i at time i*dt)."""

    def __init__(self, p0, target, band: float, dt: float):
        p0 = np.asarray(p0, dtype=float)
        d = np.asarray(target, dtype=float) - p0
        self.n = d.shape[0] if d.ndim else 1
        self.p0 = p0
        self.moving = np.abs(d) > 0.0
        self.inv_d = np.where(self.moving, 1.0 / np.where(self.moving, d, 1.0), 0.0)
        self.band, self.dt = band, dt
        self.t10 = np.full(self.n, np.nan)
        self.t90 = np.full(self.n, np.nan)
        self.ymax = np.full(self.n, -np.inf)
        self.settle = np.full(self.n, np.nan)
        self.y_prev = None
        self.inside_prev = None
        self.done10 = self.done90 = False

    def _cross(self, tk, y, level, store, done):
        hit = (y >= level) & np.isnan(store)
        if hit.any():
            if self.y_prev is None:
                store[hit] = tk
            else:
                u0, u1 = self.y_prev[hit], y[hit]
                den = u1 - u0
                f = np.where(den != 0.0, (level - u0) / np.where(den != 0.0, den, 1.0), 0.0)
                store[hit] = (tk - self.dt) + f * self.dt
            done = not np.isnan(store).any()
        return done

    def update(self, i: int, p) -> None:
        tk = i * self.dt
        y = (p - self.p0) * self.inv_d
        if not self.done10:
            self.done10 = self._cross(tk, y, 0.1, self.t10, False)
        if not self.done90:
            self.done90 = self._cross(tk, y, 0.9, self.t90, False)
        np.maximum(self.ymax, y, out=self.ymax)
        inside = np.abs(y - 1.0) <= self.band
        if self.inside_prev is None:
            self.settle[inside] = tk
        else:
            enter = inside > self.inside_prev
            if enter.any():      # entry interpolated exactly as quadlink.analysis.metrics.step_metrics does it
                e0, e1 = np.abs(self.y_prev[enter] - 1.0), np.abs(y[enter] - 1.0)
                den = e0 - e1
                f = np.where(den != 0.0, (e0 - self.band) / np.where(den != 0.0, den, 1.0), 1.0)
                self.settle[enter] = (tk - self.dt) + f * self.dt
            # a later exit needs no bookkeeping: the next entry overwrites, and result() drops vehicles
            # that end outside the band
        self.inside_prev = inside
        self.y_prev = y

    def result(self) -> dict:
        rise = self.t90 - self.t10
        over = 100.0 * np.maximum(self.ymax - 1.0, 0.0)
        settle = self.settle.copy()
        if self.inside_prev is not None:
            settle[~self.inside_prev] = np.nan
        for a in (rise, over, settle):
            a[~self.moving] = np.nan
        return {"rise_s": rise, "overshoot_pct": over, "settling_s": settle, "moving": self.moving.copy()}


class ChatterStream:
    """Sign changes of the 6 sliding variables and sum of (dU/dt)^2 of U1..U4, for N vehicles."""

    def __init__(self, n: int, dt: float):
        self.n, self.dt = n, dt
        self.flips = np.zeros((6, n), dtype=np.int64)
        self.dudt2 = np.zeros((4, n))
        self.last_pos = np.zeros((6, n), dtype=bool)   # last non-zero sign was + ...
        self.seen = np.zeros((6, n), dtype=bool)       # ... and there was one (exact zeros are skipped)
        self.u_prev = None
        self._du = np.empty(n)

    def update(self, s, u) -> None:
        lp, seen = self.last_pos, self.seen
        for k in range(6):
            pos, neg = s[k] > 0.0, s[k] < 0.0
            if np.ndim(pos) == 0:
                pos, neg = np.full(self.n, pos), np.full(self.n, neg)
            self.flips[k] += seen[k] & ((pos & ~lp[k]) | (neg & lp[k]))
            lp[k] = pos | (lp[k] & ~neg)
            seen[k] |= pos | neg
        if self.u_prev is not None:
            du = self._du
            for k in range(4):
                np.subtract(u[k], self.u_prev[k], out=du)
                du *= du
                self.dudt2[k] += du
        self.u_prev = u[:4]

    def result(self, n_samples: int):
        """(sign flips per second (N, 6), RMS dU/dt (N, 4)) over n_samples samples."""
        span = max(n_samples - 1, 1)
        return (self.flips.T / (span * self.dt)), np.sqrt(self.dudt2.T / span) / self.dt
