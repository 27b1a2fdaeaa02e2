"""The one definition of "diverged", for the offline loops (simulate, the batch engine) and `quadlink fly`.

A run has diverged when the state is not finite, the vehicle tilts past the envelope's `max_tilt_rad`
(|roll| or |pitch|), or it is farther from the target than `distance_factor` x the distance at the start
plus `margin_m`. Two envelopes use that one definition:

    OFFLINE  tilt 90 deg (the paper's own bound |phi|, |theta| <= pi/2, eq 1, where the Euler model and eq 41
             break down), 3 x the initial distance + 10 m          -- simulate, montecarlo, tune
    FLIGHT   tilt 60 deg, 1 x the initial distance + 5 m (a real vehicle is stopped long before)
                                                                    -- quadlink fly (offboard/linkguard.py)

Exit status of the commands that fly (quadlink fly, demo): EXIT_OK, EXIT_ABORTED (a flight that started and
was ended by a safety rule, divergence included), EXIT_REFUSED (refused before arming / bad configuration),
EXIT_INTERRUPTED (Ctrl-C). `quadlink simulate` exits EXIT_OK on a divergence it reports (showing the
as-printed laws diverge is its point).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadlink.core.model import PHI, THETA, X, Y, Z

EXIT_OK, EXIT_ABORTED, EXIT_REFUSED, EXIT_INTERRUPTED = 0, 1, 2, 130


@dataclass(frozen=True)
class Envelope:
    max_tilt_rad: float          # |roll|, |pitch| beyond this: diverged
    distance_factor: float       # farther from the target than factor x initial distance ...
    margin_m: float              # ... + margin: diverged

    def __post_init__(self):
        for name in ("max_tilt_rad", "distance_factor", "margin_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"Envelope.{name} must be a finite number > 0, got {v!r}")

    def limit_m(self, d0_m):
        """Largest allowed distance to the target [m] for an initial distance d0_m (float or array)."""
        return self.distance_factor * d0_m + self.margin_m


OFFLINE = Envelope(0.5 * math.pi, 3.0, 10.0)
FLIGHT = Envelope(math.radians(60.0), 1.0, 5.0)
DIVERGENCE_FACTOR, DIVERGENCE_MARGIN_M = OFFLINE.distance_factor, OFFLINE.margin_m   # (the old names)


class Monitor:
    """Divergence of one vehicle (floats) or N (arrays of the model's 12 components) against an Envelope.

    ok(x) is the cheap per-tick test; reason(x) says why, once it failed. For arrays ok() returns a bool
    array; the finiteness test (a sum over all 12 components) runs only when check_finite is set, because a
    NaN reaches the angles or the position within a tick and fails those comparisons anyway."""

    def __init__(self, envelope: Envelope, start_xyz, target_xyz):
        self.envelope = envelope
        self.start, self.target = tuple(start_xyz), tuple(target_xyz)
        tx, ty, tz = self.target
        d0 = ((tx - start_xyz[0]) ** 2 + (ty - start_xyz[1]) ** 2 + (tz - start_xyz[2]) ** 2) ** 0.5
        self.d0 = d0
        self.err_max2 = envelope.limit_m(d0) ** 2
        self.tilt = envelope.max_tilt_rad

    @classmethod
    def for_model(cls, envelope: Envelope, x, target_xyz) -> Monitor:
        return cls(envelope, (x[X], x[Y], x[Z]), target_xyz)

    def disable(self) -> None:
        """Keep running after a divergence without reporting it again (stop_on_divergence=False)."""
        self.err_max2 = math.inf
        self.tilt = math.inf

    def ok(self, x, check_finite: bool = True):
        tx, ty, tz = self.target
        ex, ey, ez = x[X] - tx, x[Y] - ty, x[Z] - tz
        tilt = self.tilt
        if isinstance(ex, float):
            return abs(x[PHI]) <= tilt and abs(x[THETA]) <= tilt and ex * ex + ey * ey + ez * ez <= self.err_max2
        import numpy as np                     # arrays only (batch): numpy costs a process ~50 ms to import
        ok = (np.abs(x[PHI]) <= tilt) & (np.abs(x[THETA]) <= tilt) & (ex * ex + ey * ey + ez * ez <= self.err_max2)
        if check_finite:
            ok &= np.isfinite(sum(x))
        return ok

    def reason(self, x) -> str:
        """One line: why a (scalar) state is outside the envelope."""
        tx, ty, tz = self.target
        d = math.sqrt((x[X] - tx) ** 2 + (x[Y] - ty) ** 2 + (x[Z] - tz) ** 2)
        env = self.envelope
        if not math.isfinite(sum(x)):
            return "state not finite"
        if abs(x[PHI]) > self.tilt or abs(x[THETA]) > self.tilt:
            return (f"tumbled: |roll| or |pitch| > {math.degrees(self.tilt):.0f} deg"
                    + (" (eq 1 bound)" if env is OFFLINE else ""))
        return (f"position error {d:.1f} m > {env.distance_factor:g} x initial distance + {env.margin_m:g} m")
