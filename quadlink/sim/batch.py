"""Batch closed loop: N vehicles at once, one numpy array of shape (N,) per state component (issue 6).

There is no batch copy of the equations. The model (quadlink.core.model.rk4_step / rk4_steps), the mixer
(quadlink.core.mixer.mix), the controllers (quadlink.control.make_controller: SMC, PID) and the loop
(quadlink.sim.loop.run) are the single-vehicle code itself, run on arrays: ops=ARRAY, trig=numpy, and parameter objects whose fields are
(N,) arrays. This module only supplies

* `Stacked` (quadlink/sim/stacked.py): a struct-of-arrays view of N Airframe or N Gains dataclasses, the same
  attribute names
  as the dataclass, so the shared code reads `gains.alpha_z_1_s` and gets the (N,) array (or a plain
  float when every vehicle has the same value -- numpy broadcasts it, and the loop is cheaper);
* the loop itself (`simulate_batch`), the same tick/physics schedule as quadlink.sim.closedloop.simulate
  (controller at rate_hz, rotor speeds held, RK4 at physics_hz, optional first-order motor lag), plus
  what a robustness study needs and the scalar loop does not: the controller's *model* may differ from the
  plant (nominal gains/airframe on a perturbed vehicle), the rotor-speed limit is the plant's, and a
  per-vehicle wind acts through the linear drag;
* streaming step metrics and chattering figures (quadlink.analysis.batch_metrics), so memory is O(N), not
  O(N x samples); `record=True` also keeps the full log for small N (tests).

    plant = Stacked.broadcast(load_airframe(), 1000, mass_kg=np.linspace(0.5, 0.8, 1000))
    res = simulate_batch(plant, load_gains(), duration_s=10.0, model=load_airframe())
    res.converged.mean(), res.settling_s["z"]
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from quadlink.analysis.batch_metrics import ChatterStream, StepStream
from quadlink.control.protocol import Reference
from quadlink.control.registry import has_own_gains, make_controller
from quadlink.core.model import coefficients, hover_state, rotor_inputs
from quadlink.core.ops import ARRAY
from quadlink.core.params import load_gains
from quadlink.core.state import StateBatch
from quadlink.sim import loop
from quadlink.sim.closedloop import CONTROLLER_COLUMNS, INTERNALS_OF_COLUMN, LOG_COLUMNS
from quadlink.sim.monitor import OFFLINE, Monitor
from quadlink.sim.stacked import Stacked, _as_stacked, _n_of, replace_columns  # noqa: F401 (re-exported)

AXES = ("x", "y", "z")
_AXIS_INDEX = {"x": 8, "y": 10, "z": 6}        # state index of each position axis (paper frame)


# ------------------------------------------------------------------------------------------------------
class Wind:
    """Per-vehicle wind [m/s, paper frame]: a constant mean plus a sum-of-sines gust

        w_a(t) = mean_a + sum_k amp_ak sin(phase_ak + 2 pi f_ak t)            a = x, y, z

    All fields are arrays of shape (3, N) (mean) or (3, K, N). The gust is advanced by exact phasor
    rotation once per control tick (cheap: no trig in the loop) and held over the tick. It acts on the
    vehicle through the plant's linear_drag_N_s_m (quadlink.core.model), so it needs a non-zero drag."""

    def __init__(self, mean, amp=None, freq_hz=None, phase=None):
        self.mean = np.asarray(mean, dtype=float)
        if self.mean.ndim == 1:
            self.mean = self.mean[:, None]
        self.n = self.mean.shape[1]
        if amp is None:
            self.amp = np.zeros((3, 0, self.n))
            self.freq_hz = self.phase = self.amp
        else:
            self.amp, self.freq_hz, self.phase = (np.asarray(a, dtype=float) for a in (amp, freq_hz, phase))

    def start(self, dt: float):
        """Return a stepper; stepper() gives the wind (wx, wy, wz) for the next tick (first call: t = 0)."""
        mean, amp = self.mean, self.amp
        if amp.shape[1] == 0:
            wx, wy, wz = (m if np.any(m != m[0]) else float(m[0]) for m in mean)

            def const():
                return wx, wy, wz
            return const
        c, s = np.cos(self.phase), np.sin(self.phase)
        dth = 2.0 * math.pi * self.freq_hz * dt
        cr, sr = np.cos(dth), np.sin(dth)
        state = [c, s]

        def step():
            c, s = state
            g = (amp * s).sum(axis=1) + mean
            state[0], state[1] = c * cr - s * sr, s * cr + c * sr
            return g[0], g[1], g[2]
        return step

    def at(self, t: float):
        """Exact wind at time t [s] (for tests and plots)."""
        g = (self.amp * np.sin(self.phase + 2.0 * math.pi * self.freq_hz * t)).sum(axis=1) + self.mean
        return g[0], g[1], g[2]


# ------------------------------------------------------------------------------------------------------
@dataclass
class BatchResult:
    n: int
    duration_s: float
    rate_hz: float
    physics_hz: float
    rise_s: dict                     # axis -> (N,) [s], NaN where the 90 % level was never reached
    overshoot_pct: dict              # axis -> (N,) [%]
    settling_s: dict                 # axis -> (N,) [s], NaN where it never settles (2 % band)
    final_error_m: np.ndarray        # (N, 3): x, y, z target minus position at the end
    diverged: np.ndarray             # (N,) bool: as quadlink.sim.closedloop judges it (not finite, tumbled, far off)
    converged: np.ndarray            # (N,) bool: not diverged and every moving axis settled, in band at the end
    sign_flips_per_s: np.ndarray     # (N, 6): s2, s4, s6, s8, s_x, s_y sign changes per second
    dudt_rms: np.ndarray             # (N, 4): RMS of dU1/dt [N/s], dU2..4/dt [N m/s]
    max_tilt_deg: np.ndarray         # (N,) largest tilt reached
    wall_s: float = 0.0
    log: np.ndarray | None = None    # (n_ticks, len(LOG_COLUMNS), N) when record=True
    notes: list = field(default_factory=list)

    @property
    def vehicle_steps(self) -> int:
        """Physics steps x vehicles simulated (the benchmark's unit)."""
        return int(round(self.duration_s * self.physics_hz)) * self.n

    def metrics(self, i: int) -> dict:
        """Vehicle i in the metrics.json layout of `quadlink simulate` ({axis: {rise_time_s, ...}})."""
        def num(v):
            return None if not math.isfinite(v) else float(v)
        return {a: {"rise_time_s": num(self.rise_s[a][i]), "overshoot_pct": num(self.overshoot_pct[a][i]),
                    "settling_time_s": num(self.settling_s[a][i])} for a in AXES}


def simulate_batch(plant, gains, target=(10.0, 10.0, 10.0), duration_s: float = 20.0, *, model=None,
                   yaw_rad: float = 0.0, rate_hz: float = 250.0, physics_hz: float = 1000.0,
                   as_printed=False, reference: str | None = None, mixer_mode: str = "attitude_priority",
                   wind: Wind | None = None, x0=None, band: float = 0.02, hold_s: float = 0.0,
                   record: bool = False, trig=None, controller: str = "smc", **controller_options) -> BatchResult:
    """Fly N vehicles from rest to `target` at once; the same loop as quadlink.sim.closedloop.simulate
    (quadlink.sim.loop.run on arrays).

    plant   Airframe or Stacked(Airframe): the vehicles being flown.
    gains   the controller's gains: Gains or Stacked(Gains) for the SMC (one switching function and law for the
            whole batch), PIDGains or None for controller="pid".
    model   what the controller and mixer believe: None = the plant itself (exactly what sim.simulate
            does), or an Airframe / Stacked(Airframe) (e.g. the nominal airframe on perturbed vehicles).
    target  (x, y, z) [m], floats or (N,) arrays.   x0: 12 state components (floats or (N,) arrays).
    wind    Wind, acting through plant.linear_drag_N_s_m.
    band    settling band as a fraction of the step (0.02 = 2 %); hold_s: a vehicle converges only if
            it settled at least hold_s before the end.
    trig    sin/cos namespace for the physics (default numpy).
    controller, as_printed, reference, **controller_options: as quadlink.sim.closedloop.simulate.
    """
    t_wall = time.perf_counter()
    smc_family = not has_own_gains(controller)          # the SMC variants take (Stacked) Gains
    n = _n_of(plant, gains if smc_family else None, model if isinstance(model, Stacked) else None)
    if wind is not None:
        if n == 1 and wind.n > 1:
            n = wind.n
        elif wind.n not in (1, n):
            raise ValueError(f"wind is for {wind.n} vehicles, the batch has {n}")
    plant = _as_stacked(plant, n)
    if smc_family:
        gains = _as_stacked(gains if gains is not None else load_gains(), n)
        if not isinstance(gains.function, str):
            raise ValueError("gains field function must be the same for every vehicle of a batch")
    n_sub = loop.check_rates(rate_hz, physics_hz)
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ValueError(f"duration_s must be a finite number > 0, got {duration_s!r}")

    pc = coefficients(plant)                         # plant (truth)
    if model is None:
        mc, believed = pc, plant
    else:
        believed = model
        mc = coefficients(model)
    if as_printed:
        controller, controller_options["as_printed"] = "smc-as-printed", as_printed
    if reference is not None:
        controller_options["reference"] = reference
    ctl = make_controller(controller, believed, gains, rate_hz, ops=ARRAY, coeffs=mc, **controller_options)

    def vec(v):
        return np.array(np.broadcast_to(np.asarray(v, dtype=float), (n,)))
    x = [vec(v) for v in (x0 if x0 is not None else hover_state())]
    tgt = tuple(vec(v) for v in target)
    ref = Reference(tgt, yaw_rad=yaw_rad)
    ctl.reset(StateBatch.from_model(x), ref)
    w_hover = np.sqrt(plant.mass_kg * plant.gravity_m_s2 / (4.0 * plant.thrust_coeff_N_s2))
    w = [vec(w_hover)] * 4
    dt = 1.0 / rate_hz
    # the rotors' physical limit is the plant's; the mixer clips to the controller's belief
    phys = loop.Plant(pc, physics_hz, n_sub, plant.motor_tau_s,
                      wind_step=wind.start(dt) if wind is not None else None,
                      omega_limit=plant.omega_max_rad_s if model is not None else None,
                      trig=trig if trig is not None else ARRAY)   # numpy's sin/cos, plus ops.cos_from_sin
    n_ticks = int(round(duration_s * rate_hz)) + 1
    rec = _BatchRecorder(n, n_ticks, x, tgt, band, dt, mc, ctl.internals_names, record)
    monitor = Monitor(OFFLINE, (x[8], x[10], x[6]), tgt)
    with np.errstate(all="ignore"):
        x, _ = loop.run(ctl, ref, phys, x, w, n_ticks, rate_hz, coeffs=mc, monitor=monitor, recorder=rec,
                        mixer_mode=mixer_mode, ops=ARRAY)

    diverged = rec.diverged
    rise, over, settle = {}, {}, {}
    moving = np.zeros(n, dtype=bool)
    ok = ~diverged
    for a in AXES:
        r = rec.streams[a].result()
        rise[a], over[a], settle[a] = r["rise_s"], r["overshoot_pct"], r["settling_s"]
        mv = r["moving"]
        moving |= mv
        ok &= ~mv | (np.isfinite(settle[a]) & (settle[a] <= duration_s - hold_s))
        for d in (rise[a], over[a], settle[a]):
            d[diverged] = np.nan
    fe = np.stack([tgt[k] - x[_AXIS_INDEX[a]] for k, a in enumerate(AXES)], axis=1)
    flips, dudt = rec.chatter.result(n_ticks)
    return BatchResult(n=n, duration_s=(n_ticks - 1) * dt, rate_hz=rate_hz, physics_hz=physics_hz,
                       rise_s=rise, overshoot_pct=over, settling_s=settle, final_error_m=fe, diverged=diverged,
                       converged=ok & moving, sign_flips_per_s=flips, dudt_rms=dudt,
                       max_tilt_deg=np.degrees(np.arccos(np.clip(rec.cos_tilt_min, -1.0, 1.0))),
                       wall_s=time.perf_counter() - t_wall, log=rec.log)


_SLIDING = ("s2_rad_s", "s4_rad_s", "s6_rad_s", "s8_m_s", "sx_m_s", "sy_m_s")


class _BatchRecorder:
    """Streaming step metrics, chattering (sign flips of the SMC's sliding variables, NaN-free zero for a
    controller without them), peak tilt, divergence flags and, with record=True, the full log."""

    def __init__(self, n, n_ticks, x, tgt, band, dt, mc, names, record):
        self.streams = {a: StepStream(x[_AXIS_INDEX[a]], tgt["xyz".index(a)], band, dt) for a in AXES}
        self.chatter = ChatterStream(n, dt)
        self.mc = mc
        self.names = tuple(names)
        self.s_idx = tuple(self.names.index(k) if k in self.names else None for k in _SLIDING)
        self.col_idx = tuple((j, self.names.index(INTERNALS_OF_COLUMN[c])) for j, c in enumerate(CONTROLLER_COLUMNS)
                             if INTERNALS_OF_COLUMN[c] in self.names)
        self.log = np.full((n_ticks, len(LOG_COLUMNS), n), np.nan) if record else None
        self.diverged = np.zeros(n, dtype=bool)
        self.cos_tilt_min = np.ones(n)

    def record(self, i, t, x, wc, ctl):
        ud = rotor_inputs(wc, self.mc)                # what the rotors can deliver (as sim.closedloop logs)
        for a in AXES:
            self.streams[a].update(i, x[_AXIS_INDEX[a]])
        iv = ctl.internals_values()
        self.chatter.update(tuple(iv[k] if k is not None else np.nan for k in self.s_idx), ud)
        np.minimum(self.cos_tilt_min, np.cos(x[0]) * np.cos(x[2]), out=self.cos_tilt_min)
        if self.log is not None:
            row = self.log[i]
            row[0] = t
            row[1:13] = x
            row[13:17] = ud[:4]
            row[17:21] = wc
            for j, k in self.col_idx:
                row[21 + j] = iv[k]

    def check(self, i, ok_now) -> None:
        self.diverged |= ~ok_now


__all__ = ["Stacked", "Wind", "BatchResult", "simulate_batch", "replace_columns", "AXES"]
