"""Offline closed loop (no networking): model + SMC + mixer + optional motor lag, paper frame, z up.

Physics runs at physics_hz (RK4, eqs 15-21), the controller at rate_hz with the rotor speeds held in
between (zero-order hold), exactly as over MAVLink. The log is taken at the controller rate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .control.controller import SMCController
from .mixer import mix
from .model import coefficients, hover_state, rk4_step, rotor_inputs
from .params import Airframe, Gains

LOG_COLUMNS = ("t", "phi", "p", "theta", "q", "psi", "r", "z", "vz", "x", "vx", "y", "vy",
               "U1", "U2", "U3", "U4", "w1", "w2", "w3", "w4",
               "s2", "s4", "s6", "s8", "sx", "sy", "z1", "z3", "z5", "z7", "ex", "ey",
               "phi_ref", "theta_ref", "psi_ref", "xr", "yr", "zr")


@dataclass
class SimResult:
    log: np.ndarray                      # (n, len(LOG_COLUMNS))
    target: tuple
    rate_hz: float
    physics_hz: float
    diverged: bool = False
    notes: list = field(default_factory=list)

    def col(self, name: str) -> np.ndarray:
        return self.log[:, LOG_COLUMNS.index(name)]


def simulate(airframe: Airframe, gains: Gains, target=(10.0, 10.0, 10.0), duration_s: float = 20.0, *,
             yaw_rad: float = 0.0, rate_hz: float = 250.0, physics_hz: float = 1000.0, as_printed: bool = False,
             reference: str | None = None, mixer_mode: str = "attitude_priority", x0=None) -> SimResult:
    """Fly from rest (default: the origin) to `target` (paper frame, m) and log every control tick."""
    n_sub = int(round(physics_hz / rate_hz))
    if n_sub < 1 or abs(n_sub * rate_hz - physics_hz) > 1e-6 * physics_hz:
        raise ValueError(f"physics_hz ({physics_hz}) must be an integer multiple of rate_hz ({rate_hz})")
    c = coefficients(airframe)
    ctl = SMCController(airframe, gains, rate_hz, as_printed=as_printed, reference=reference)
    x = list(x0) if x0 is not None else hover_state()
    ctl.reset(x, target, yaw_rad)
    h = 1.0 / physics_hz
    n = int(round(duration_s * rate_hz)) + 1
    log = np.full((n, len(LOG_COLUMNS)), np.nan)
    w = [airframe.omega_hover_rad_s] * 4           # rotor speeds [rad/s] (actual)
    lag = airframe.motor_tau_s
    alpha = 1.0 - math.exp(-h / lag) if lag > 0 else 1.0
    t = 0.0
    diverged = False
    for i in range(n):
        om = w[1] + w[3] - w[0] - w[2]            # Omega (errata E9) from the measured rotor speeds
        u = ctl.update(x, om)
        wc = mix(u[0], u[1], u[2], u[3], c, mixer_mode)
        row = log[i]
        row[0] = t
        row[1:13] = x
        row[13:17] = rotor_inputs(wc, c)[:4]      # what the rotors can actually deliver
        row[17:21] = wc
        row[21:27] = ctl.s
        row[27:33] = ctl.e
        row[33:36] = ctl.attitude_ref
        pr = ctl.position_ref
        row[36], row[37], row[38] = pr[0], pr[3], pr[6]
        if not all(math.isfinite(v) and abs(v) < 1e6 for v in x):
            diverged = True
            break
        for _ in range(n_sub):
            if alpha < 1.0:
                w = [a + alpha * (b - a) for a, b in zip(w, wc)]
            else:
                w = wc
            x = rk4_step(t, x, w, c, h)
            t += h
    res = SimResult(log=log[: i + 1], target=tuple(target), rate_hz=rate_hz, physics_hz=physics_hz,
                    diverged=diverged)
    return res
