"""Offline closed loop (no networking): model + controller + mixer + optional motor lag, paper frame, z up.

Physics runs at physics_hz (RK4, eqs 15-21), the controller at rate_hz with the rotor speeds held in
between (zero-order hold), exactly as over MAVLink. The log is taken at the controller rate. The loop itself
is quadlink.sim.loop.run (shared with the batch engine), divergence is quadlink.sim.monitor's OFFLINE
envelope; any controller of quadlink.control.make_controller flies (its "wrench" output stage).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadlink.control.protocol import Reference
from quadlink.control.registry import make_controller
from quadlink.core.model import coefficients, hover_state
from quadlink.core.params import Airframe, Gains
from quadlink.sim import loop
from quadlink.sim.monitor import DIVERGENCE_FACTOR, DIVERGENCE_MARGIN_M, OFFLINE, Monitor  # noqa: F401

LOG_COLUMNS = ("t", "phi", "p", "theta", "q", "psi", "r", "z", "vz", "x", "vx", "y", "vy",
               "U1", "U2", "U3", "U4", "w1", "w2", "w3", "w4",
               "s2", "s4", "s6", "s8", "sx", "sy", "z1", "z3", "z5", "z7", "ex", "ey",
               "phi_ref", "theta_ref", "psi_ref", "xr", "yr", "zr")


# the log's controller columns and the internals() names they are filled from (NaN if a controller lacks one)
INTERNALS_OF_COLUMN = {"s2": "s2_rad_s", "s4": "s4_rad_s", "s6": "s6_rad_s", "s8": "s8_m_s", "sx": "sx_m_s",
                       "sy": "sy_m_s", "z1": "z1_rad", "z3": "z3_rad", "z5": "z5_rad", "z7": "z7_m", "ex": "ex_m",
                       "ey": "ey_m", "phi_ref": "phi_ref_rad", "theta_ref": "theta_ref_rad",
                       "psi_ref": "psi_ref_rad", "xr": "x_ref_m", "yr": "y_ref_m", "zr": "z_ref_m"}
CONTROLLER_COLUMNS = LOG_COLUMNS[21:]


@dataclass
class SimResult:
    log: np.ndarray                      # (n, len(LOG_COLUMNS))
    target: tuple
    rate_hz: float
    physics_hz: float
    diverged: bool = False
    notes: list = field(default_factory=list)
    controller: str = "smc"
    internals: dict = field(default_factory=dict)   # the controller's internals() names -> (n,) arrays

    def col(self, name: str) -> np.ndarray:
        if name in LOG_COLUMNS:
            return self.log[:, LOG_COLUMNS.index(name)]
        return self.internals[name]


def controller_columns(names, values) -> np.ndarray:
    """(n, len(CONTROLLER_COLUMNS)) log block from a controller's internals (names, (n, k) values)."""
    values = np.asarray(values, dtype=float).reshape(-1, len(names))
    out = np.full((values.shape[0], len(CONTROLLER_COLUMNS)), np.nan)
    for j, col in enumerate(CONTROLLER_COLUMNS):
        key = INTERNALS_OF_COLUMN[col]
        if key in names:
            out[:, j] = values[:, names.index(key)]
    return out


class _Recorder:
    """Keeps references to every tick's state, rotor speeds and internals; columns are built at the end."""

    def __init__(self):
        self.x, self.w, self.iv, self.notes = [], [], [], []
        self._ax, self._aw, self._ai = self.x.append, self.w.append, self.iv.append

    def record(self, i, t, x, wc, ctl):
        self._ax(x)                               # x is never modified in place (rk4 returns new lists)
        self._aw(wc)
        self._ai(ctl.internals_values())

    def diverged(self, i, t, why):
        self.notes.append(f"diverged at t={t:.2f} s: {why}")


def simulate(airframe: Airframe, gains: Gains | None = None, target=(10.0, 10.0, 10.0), duration_s: float = 20.0,
             *, yaw_rad: float = 0.0, rate_hz: float = 250.0, physics_hz: float = 1000.0, as_printed=False,
             reference: str | None = None, mixer_mode: str = "attitude_priority", x0=None,
             stop_on_divergence: bool = True, controller: str = "smc", **controller_options) -> SimResult:
    """Fly from rest (default: the origin) to `target` (paper frame, m) and log every control tick.

    controller: a name of quadlink.control.registry.CONTROLLERS ("smc", "pid"; as_printed=all|altitude|
    attitude selects "smc-as-printed"); gains: that controller's gains (None = its defaults).
    The run is flagged `diverged` (and, with stop_on_divergence, stopped) when the state stops being
    finite, the vehicle tumbles past the paper's own attitude bound |phi|, |theta| <= pi/2 (eq 1, where
    the Euler model and eq 41 break down), or the position error grows beyond DIVERGENCE_FACTOR times the
    initial distance plus DIVERGENCE_MARGIN_M (quadlink.sim.monitor.OFFLINE). notes[] then holds a one-line
    reason with the time."""
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be a finite number > 0, got {duration_s!r}")
    n_sub = loop.check_rates(rate_hz, physics_hz)
    c = coefficients(airframe)
    if as_printed:
        controller, controller_options["as_printed"] = "smc-as-printed", as_printed
    if reference is not None:
        controller_options["reference"] = reference
    ctl = make_controller(controller, airframe, gains, rate_hz, coeffs=c, **controller_options)
    x = list(x0) if x0 is not None else hover_state()
    tx, ty, tz = (float(v) for v in target)
    ref = Reference((tx, ty, tz), yaw_rad=yaw_rad)
    ctl.reset(loop.VehicleState.from_model(x), ref)
    monitor = Monitor.for_model(OFFLINE, x, (tx, ty, tz))
    plant = loop.Plant(c, physics_hz, n_sub, airframe.motor_tau_s)
    n = int(round(duration_s * rate_hz)) + 1
    rec = _Recorder()
    w = [airframe.omega_hover_rad_s] * 4           # rotor speeds [rad/s] (actual)
    loop.run(ctl, ref, plant, x, w, n, rate_hz, coeffs=c, monitor=monitor, recorder=rec, mixer_mode=mixer_mode,
             stop_on_divergence=stop_on_divergence)
    m = len(rec.x)
    dt_tick = n_sub / physics_hz
    wl = np.array(rec.w, dtype=float).reshape(m, 4)
    sq = wl * wl
    bl = c.thrust_coeff_N_s2 * c.arm_length_m
    # what the rotors actually deliver (eqs 19-20 of the saturated speeds), not what was asked for
    u_log = np.column_stack([c.thrust_coeff_N_s2 * sq.sum(axis=1), bl * (sq[:, 3] - sq[:, 1]),
                             bl * (sq[:, 2] - sq[:, 0]), c.drag_coeff_N_m_s2 * (sq[:, 0] + sq[:, 2] - sq[:, 1] - sq[:, 3])])
    names = tuple(ctl.internals_names)
    iv = np.array(rec.iv, dtype=float).reshape(m, len(names))
    log = np.column_stack([np.arange(m) * dt_tick, np.array(rec.x, dtype=float).reshape(m, 12), u_log, wl,
                           controller_columns(names, iv)])
    assert log.shape[1] == len(LOG_COLUMNS)
    return SimResult(log=log, target=(tx, ty, tz), rate_hz=rate_hz, physics_hz=physics_hz,
                     diverged=bool(rec.notes), notes=rec.notes, controller=ctl.name,
                     internals={k: iv[:, j] for j, k in enumerate(names)})
