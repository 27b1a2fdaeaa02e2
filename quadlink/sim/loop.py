"""The one closed-loop driver: plant, controller, allocator (mixer), monitor, recorder.

    tick i (t = i / rate_hz):  state = VehicleState | StateBatch (from the plant's list, Omega from the rotors)
                               cmd   = controller.update(state, reference, t)       (quadlink.control.protocol)
                               w     = allocate(cmd)                                 (mixer: U1..U4 -> rotor speeds)
                               recorder.record(i, t, x, w, controller)
                               monitor.ok(x) or stop                                 (quadlink.sim.monitor)
                               x     = plant.advance(x, w)                           (RK4 at physics_hz, ZOH)

`quadlink simulate` (sim/closedloop.py) runs it on floats, the batch engine (sim/batch.py) on (N,) arrays,
and the bundled vehicle's onboard loop (sim_vehicle/modes.py) calls `control_step` -- the first three lines --
each control period with its own physics. The plant integrates the model's 12-list (quadlink.core.model);
everything else sees the VehicleState built from it (no copy: VehicleState.from_model keeps the list).
"""
from __future__ import annotations

import math

from quadlink.control.protocol import BodyWrench
from quadlink.core import model as _model
from quadlink.core.mixer import mix
from quadlink.core.ops import SCALAR
from quadlink.core.state import StateBatch, VehicleState


def check_rates(rate_hz: float, physics_hz: float) -> int:
    """Physics sub-steps per control tick; raises if physics_hz is not an integer multiple of rate_hz."""
    for name, v in (("rate_hz", rate_hz), ("physics_hz", physics_hz)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    n_sub = int(round(physics_hz / rate_hz))
    if n_sub < 1 or abs(n_sub * rate_hz - physics_hz) > 1e-6 * physics_hz:
        raise ValueError(f"physics_hz ({physics_hz}) must be an integer multiple of rate_hz ({rate_hz})")
    return n_sub


def allocate(cmd, coeffs, mixer_mode: str = "attitude_priority", ops=SCALAR):
    """A BodyWrench -> rotor speeds [rad/s] x4 (the mixer, inverse of eqs 19-20). The offline plant has no
    attitude or rate controller of its own, so only the full-wrench stage can drive it."""
    if type(cmd) is not BodyWrench:
        raise ValueError(f"the offline plant needs a BodyWrench (controller output 'wrench'), got "
                         f"{type(cmd).__name__}")
    tq = cmd.torque_N_m
    return mix(cmd.thrust_N, tq[0], tq[1], tq[2], coeffs, mixer_mode, ops)


def control_step(ctl, x, reference, t_s: float, omega_rel, coeffs, mixer_mode: str = "attitude_priority",
                 ops=SCALAR):
    """One controller tick on the model's list x: (command, rotor speeds). The shared core of every loop."""
    st = (VehicleState if ops is SCALAR else StateBatch).from_model(x, t_s, omega_rel)
    cmd = ctl.update(st, reference, t_s)
    return cmd, allocate(cmd, coeffs, mixer_mode, ops)


class Plant:
    """The model integrated at physics_hz over one control tick with the rotor speeds held (zero-order hold),
    with an optional first-order rotor lag, wind (batch), and the plant's own rotor-speed limit."""

    def __init__(self, coeffs, physics_hz: float, n_sub: int, motor_tau_s=0.0, *, wind_step=None,
                 omega_limit=None, trig=math):
        self.c, self.h, self.n_sub, self.trig = coeffs, 1.0 / physics_hz, n_sub, trig
        self.wind_step = wind_step
        self.omega_limit = omega_limit
        tau = motor_tau_s
        import numpy as np             # not at module level: numpy costs every process ~50 ms to import
        self.lag = not (np.isscalar(tau) and tau == 0.0)
        if self.lag:
            with np.errstate(divide="ignore"):
                a = np.where(np.asarray(tau) > 0, 1.0 - np.exp(-self.h / np.asarray(tau, dtype=float)), 1.0)
            self.alpha = float(a) if np.ndim(a) == 0 else a
        self.t = 0.0

    def advance(self, x, w, w_cmd):
        """(x, w) one control tick later, for commanded rotor speeds w_cmd."""
        c, h, n_sub, trig = self.c, self.h, self.n_sub, self.trig
        if self.omega_limit is not None:
            import numpy as np
            w_cmd = [np.minimum(v, self.omega_limit) for v in w_cmd]
        wind = self.wind_step() if self.wind_step is not None else (0.0, 0.0, 0.0)
        if not self.lag:
            x = _model.rk4_steps(self.t, x, w_cmd, c, h, n_sub, wind, trig)
            self.t += n_sub * h
            return x, w_cmd
        a = self.alpha
        for _ in range(n_sub):
            w = [wi + a * (wc - wi) for wi, wc in zip(w, w_cmd)]
            x = _model.rk4_step(self.t, x, w, c, h, wind, trig)
            self.t += h
        return x, w


def run(ctl, reference, plant: Plant, x, w, n_ticks: int, rate_hz: float, *, coeffs, monitor, recorder,
        mixer_mode: str = "attitude_priority", ops=SCALAR, stop_on_divergence: bool = True):
    """Drive the loop for n_ticks ticks (the last one recorded, not integrated). Returns (x, ticks run).

    Scalar runs stop at the first divergence (recorder.diverged(i, t, reason) is told) unless
    stop_on_divergence is False; batch runs never stop, the recorder gets the per-vehicle ok flags."""
    dt = 1.0 / rate_hz
    batch = ops is not SCALAR
    make = StateBatch.from_model if batch else VehicleState.from_model
    update, record, advance, ok = ctl.update, recorder.record, plant.advance, monitor.ok
    i = 0
    for i in range(n_ticks):
        t = i * dt
        om = w[1] + w[3] - w[0] - w[2]                 # Omega (errata E9) from the actual rotor speeds
        cmd = update(make(x, t, om), reference, t)
        if type(cmd) is not BodyWrench:
            allocate(cmd, coeffs)                      # raises the one-line error
        tq = cmd.torque_N_m
        wc = mix(cmd.thrust_N, tq[0], tq[1], tq[2], coeffs, mixer_mode, ops)
        record(i, t, x, wc, ctl)
        if batch:
            recorder.check(i, monitor.ok(x, check_finite=(i % 25 == 0 or i == n_ticks - 1)))
        elif not ok(x):
            recorder.diverged(i, t, monitor.reason(x))
            if stop_on_divergence:
                return x, i + 1
            monitor.disable()
        if i == n_ticks - 1:
            break
        x, w = advance(x, w, wc)
    return x, i + 1


__all__ = ["Plant", "allocate", "check_rates", "control_step", "run", "SCALAR"]   # ARRAY: __getattr__


def __getattr__(name):
    if name == "ARRAY":                 # re-exported, built on first use (quadlink.core.ops: numpy)
        from quadlink.core.ops import ARRAY
        return ARRAY
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
