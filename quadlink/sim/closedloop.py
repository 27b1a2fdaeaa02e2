"""Offline closed loop (no networking): model + SMC + mixer + optional motor lag, paper frame, z up.

Physics runs at physics_hz (RK4, eqs 15-21), the controller at rate_hz with the rotor speeds held in
between (zero-order hold), exactly as over MAVLink. The log is taken at the controller rate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadlink.control.controller import SMCController
from quadlink.core.mixer import mix
from quadlink.core.model import coefficients, hover_state, rk4_step, rk4_steps
from quadlink.core.params import Airframe, Gains

DIVERGENCE_FACTOR = 3.0      # position error > 3x the initial distance ...
DIVERGENCE_MARGIN_M = 10.0   # ... plus 10 m counts as diverged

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
             yaw_rad: float = 0.0, rate_hz: float = 250.0, physics_hz: float = 1000.0, as_printed=False,
             reference: str | None = None, mixer_mode: str = "attitude_priority", x0=None,
             stop_on_divergence: bool = True) -> SimResult:
    """Fly from rest (default: the origin) to `target` (paper frame, m) and log every control tick.

    The run is flagged `diverged` (and, with stop_on_divergence, stopped) when the state stops being
    finite, the vehicle tumbles past the paper's own attitude bound |phi|, |theta| <= pi/2 (eq 1, where
    the Euler model and eq 41 break down), or the position error grows beyond DIVERGENCE_FACTOR times the
    initial distance plus DIVERGENCE_MARGIN_M. notes[] then holds a one-line reason with the time."""
    for name, v in (("duration_s", duration_s), ("rate_hz", rate_hz), ("physics_hz", physics_hz)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    n_sub = int(round(physics_hz / rate_hz))
    if n_sub < 1 or abs(n_sub * rate_hz - physics_hz) > 1e-6 * physics_hz:
        raise ValueError(f"physics_hz ({physics_hz}) must be an integer multiple of rate_hz ({rate_hz})")
    c = coefficients(airframe)
    ctl = SMCController(airframe, gains, rate_hz, as_printed=as_printed, reference=reference, coeffs=c)
    x = list(x0) if x0 is not None else hover_state()
    ctl.reset(x, target, yaw_rad)
    tx, ty, tz = (float(v) for v in target)
    d0 = math.sqrt((tx - x[8]) ** 2 + (ty - x[10]) ** 2 + (tz - x[6]) ** 2)
    err_max2 = (DIVERGENCE_FACTOR * d0 + DIVERGENCE_MARGIN_M) ** 2
    h = 1.0 / physics_hz
    n = int(round(duration_s * rate_hz)) + 1
    # the log: one reference per tick and per group, turned into columns by numpy at the end (cheaper than
    # building a 39-float row every tick)
    log_x, log_w, log_s, log_e, log_att, log_pr = [], [], [], [], [], []
    w = [airframe.omega_hover_rad_s] * 4           # rotor speeds [rad/s] (actual)
    lag = airframe.motor_tau_s
    alpha = 1.0 - math.exp(-h / lag) if lag > 0 else 1.0
    update, half_pi = ctl.update, 0.5 * math.pi
    notes = []
    dt_tick = n_sub * h
    t = 0.0
    for i in range(n):
        t = i * dt_tick
        om = w[1] + w[3] - w[0] - w[2]            # Omega (errata E9) from the measured rotor speeds
        u = update(x, om)
        wc = mix(u[0], u[1], u[2], u[3], c, mixer_mode)
        log_x.append(x)                           # x is never modified in place (rk4 returns new lists)
        log_w.append(wc)
        log_s.append(ctl.s)
        log_e.append(ctl.e)
        log_att.append(ctl.attitude_ref)
        log_pr.append(ctl.position_ref)
        ex, ey, ez = x[8] - tx, x[10] - ty, x[6] - tz
        # (a NaN anywhere reaches the angles or the position within one step and fails these comparisons)
        if not (abs(x[0]) <= half_pi and abs(x[2]) <= half_pi and ex * ex + ey * ey + ez * ez <= err_max2):
            why = ("state not finite" if not math.isfinite(sum(x)) else
                   "tumbled: |roll| or |pitch| > 90 deg (eq 1 bound)" if abs(x[0]) > half_pi or abs(x[2]) > half_pi
                   else f"position error {math.sqrt(ex * ex + ey * ey + ez * ez):.1f} m > "
                        f"{DIVERGENCE_FACTOR:g} x initial distance + {DIVERGENCE_MARGIN_M:g} m")
            notes.append(f"diverged at t={t:.2f} s: {why}")
            if stop_on_divergence:
                break
            err_max2 = math.inf
            half_pi = math.inf
        if i == n - 1:
            break
        if alpha < 1.0:
            for _ in range(n_sub):
                w = [a + alpha * (bb - a) for a, bb in zip(w, wc)]
                x = rk4_step(t, x, w, c, h)
        else:
            w = wc
            x = rk4_steps(t, x, w, c, h, n_sub)
    m = len(log_x)
    wl = np.array(log_w, dtype=float).reshape(m, 4)
    sq = wl * wl
    bl = c.thrust_coeff_N_s2 * c.arm_length_m
    # what the rotors actually deliver (eqs 19-20 of the saturated speeds), not what was asked for
    u_log = np.column_stack([c.thrust_coeff_N_s2 * sq.sum(axis=1), bl * (sq[:, 3] - sq[:, 1]),
                             bl * (sq[:, 2] - sq[:, 0]), c.drag_coeff_N_m_s2 * (sq[:, 0] + sq[:, 2] - sq[:, 1] - sq[:, 3])])
    pr = np.array(log_pr, dtype=float).reshape(m, 9)
    log = np.column_stack([np.arange(m) * dt_tick, np.array(log_x, dtype=float).reshape(m, 12), u_log, wl,
                           np.array(log_s, dtype=float).reshape(m, 6), np.array(log_e, dtype=float).reshape(m, 6),
                           np.array(log_att, dtype=float).reshape(m, 3), pr[:, 0], pr[:, 3], pr[:, 6]])
    assert log.shape[1] == len(LOG_COLUMNS)
    return SimResult(log=log, target=(tx, ty, tz), rate_hz=rate_hz, physics_hz=physics_hz,
                     diverged=bool(notes), notes=notes)
