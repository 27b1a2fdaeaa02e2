"""First-order low-pass filters for the inner loops (exact discretisation of 1 / (1 + s / (2 pi fc)))."""
from __future__ import annotations

import math


def lpf_alpha(cutoff_hz: float, dt_s: float) -> float:
    """Blend factor of y += alpha (x - y); cutoff <= 0 means no filter (alpha 1)."""
    if cutoff_hz <= 0.0:
        return 1.0
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)


class LowPass3:
    """Three independent first-order low-pass filters sharing one cutoff."""

    def __init__(self, cutoff_hz: float, dt_s: float):
        self.alpha = lpf_alpha(cutoff_hz, dt_s)
        self.y = [0.0, 0.0, 0.0]

    def reset(self, v) -> None:
        self.y = [float(a) for a in v]

    def update(self, v):
        a, y = self.alpha, self.y
        for i in range(3):
            y[i] += a * (v[i] - y[i])
        return tuple(y)
