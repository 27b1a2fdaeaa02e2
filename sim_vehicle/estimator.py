"""The state the telemetry reports: the autopilot's estimate, modelled as the true state `--latency-ms` ago plus
seeded Gaussian noise (`--noise POS VEL ATT RATE`, standard deviations in m, m/s, rad, rad/s).

Latency: the paper plant records every physics step (1 kHz, sim_vehicle.physics.Physics.history), so the delay
is honoured to 1 ms of vehicle time; the sample reported is the newest one at least `latency` old. Messages
carry the time they are sent (time_boot_ms / time_usec = now), as PX4 and ArduPilot stamp their estimator
outputs with the publication time, so a client cannot read the latency off the stamps.
Noise: one draw per sample time, shared by every message built at that time (ATTITUDE, ATTITUDE_QUATERNION,
ODOMETRY, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ... agree with each other), from the physics' noise
generator (seeded by --seed, so lockstep runs stay reproducible). Without --noise, SIM_NOISE scales the nominal
sigmas below (0 = off, the default).
"""
from __future__ import annotations

import math
from collections import deque

from quadlink.core.model import P, PHI, PSI, Q, R, THETA, VX, VY, VZ, X, Y, Z

NOMINAL_SIGMAS = (0.02, 0.02, 0.002, 0.01)      # pos [m], vel [m/s], attitude [rad], body rate [rad/s]
_GROUPS = ((X, Y, Z), (VX, VY, VZ), (PHI, THETA, PSI), (P, Q, R))


class Estimator:
    def __init__(self, physics, latency_ms: float = 0.0, sigmas=()):
        if not (math.isfinite(latency_ms) and latency_ms >= 0.0):
            raise ValueError(f"estimator latency must be a finite number >= 0 ms, got {latency_ms!r}")
        self.ph = physics
        self.latency_us = int(round(latency_ms * 1000.0))
        s = tuple(float(v) for v in sigmas)
        if len(s) > 4 or not all(math.isfinite(v) and v >= 0.0 for v in s):
            raise ValueError(f"estimator noise takes up to 4 standard deviations >= 0, got {list(sigmas)}")
        self.sigmas = s + (0.0,) * (4 - len(s)) if s else None
        self._cache_t = None
        self._cache = None
        if self.latency_us > 0:
            from sim_vehicle.physics import Physics
            if not isinstance(physics, Physics) or (type(physics).step is not Physics.step
                                                    and not getattr(physics, "records_history", False)):
                raise ValueError("--latency-ms needs a plant that records its history (--physics paper)")
            steps = int(self.latency_us / max(physics.step_s * 1e6, 1.0)) + 4
            physics.history = deque(maxlen=steps)

    def _sigmas(self):
        if self.sigmas is not None:
            return self.sigmas
        k = self.ph.noise
        return tuple(k * v for v in NOMINAL_SIGMAS) if k > 0.0 else None

    def _delayed(self, now_us: int):
        ph = self.ph
        if self.latency_us <= 0 or not ph.history:
            return list(ph.x), ph.accel_paper
        want = now_us - self.latency_us
        chosen = ph.history[0]
        for sample in reversed(ph.history):       # newest first: the newest sample at least `latency` old
            if sample[0] <= want:
                chosen = sample
                break
        return list(chosen[1]), chosen[2]

    def state(self, now_us: int):
        """(x paper frame, world acceleration paper frame) as the estimator reports them at now_us."""
        if self._cache_t == now_us:
            return self._cache
        x, acc = self._delayed(now_us)
        sig = self._sigmas()
        if sig is not None:
            g = self.ph.noise_rng.gauss
            for idx, s in zip(_GROUPS, sig):
                if s > 0.0:
                    for i in idx:
                        x[i] += s * g(0.0, 1.0)
        self._cache_t, self._cache = now_us, (x, acc)
        return self._cache
