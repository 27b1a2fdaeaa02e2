"""Helpers for the inner-loop tests: a Physics with an inner loop attached, hovering at altitude, driven directly."""
from __future__ import annotations

import math

from quadlink.control.protocol import ThrustAttitude
from quadlink.core.model import hover_state
from quadlink.core.params import load_airframe

from sim_vehicle.inner import InnerLoop, airframe_values, param_rows
from sim_vehicle.physics import Physics


def defaults(airframe_name="OS4", **over):
    vals = {r[0]: float(r[4]) for r in param_rows(None)}
    vals.update(airframe_values(airframe_name))
    vals.update(over)
    return vals


def hovering(autopilot, step_s=0.001, z_m=5.0, **over):
    """(physics, inner loop) in the air at z_m, level, rotors at hover speed, gains = shipped + airframe values."""
    af = load_airframe()
    ph = Physics(af, step_s)
    loop = InnerLoop(autopilot, step_s)
    loop.configure(defaults(af.name, **over).__getitem__, af)
    ph.attach_inner(loop)
    ph.x = hover_state(z_m)
    ph.on_ground = ph.landed = False
    ph._still_s = 0.0
    ph.w = [af.omega_hover_rad_s] * 4
    return ph, loop


def fly(ph, command_fn, seconds, every=4):
    """Run `seconds`, a new command every `every` physics steps (250 Hz at 1 kHz); returns the states."""
    out = []
    n = int(round(seconds / ph.step_s))
    for k in range(n):
        if k % every == 0:
            ph.set_rotor_command(command_fn(k * ph.step_s))
        ph.step()
        out.append(((k + 1) * ph.step_s, list(ph.x)))
    return out


def hover_cmd(loop, attitude=(0.0, 0.0, 0.0)):
    return ThrustAttitude(loop.hover * loop.thrust_max_N, attitude)


def crossing_time(trace, index, level, t0=0.0):
    """First time after t0 at which x[index] reaches `level` (sign of level decides the direction)."""
    for t, x in trace:
        if t >= t0 and (x[index] >= level if level >= 0 else x[index] <= level):
            return t - t0
    return math.inf


def hostile_float(rng, scale: float, special: tuple) -> float:
    """A random input for the bit-for-bit checks of the written-out mixers: 15 % one of `special` (signed zeros,
    NaN, infinities, exact ties), 15 % rounded to 0.01 (ties between motors), else uniform in +-scale."""
    c = rng.random()
    if c < 0.15:
        return rng.choice(special)
    return round(rng.uniform(-scale, scale), 2) if c < 0.3 else rng.uniform(-scale, scale)
