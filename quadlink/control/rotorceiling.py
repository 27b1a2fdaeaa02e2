"""The vehicle's rotor ceiling, learned in flight, for the mixer's attitude priority [ours] (docs/control.md 11.20;
[law] rotor_ceiling_floor_fraction c, 0 = off).

The controller mixes against the model's rotor ceiling w_max; a vehicle whose rotors top out lower (a weak motor, a
sagging battery: the plant's own limit) clips the rotors the mixer raised for the roll/pitch torque, and the torque is
lost at full collective (issue 10: seed 90210 run 579 asks 313-320 rad/s of rotors that give 298, the attitude runs
4-5 deg past its reference). A mixer that knew the real ceiling would lower the collective to keep the torque (PX4's
allocator, ArduPilot's motors: thrust gives way to roll/pitch).

The ceiling cannot be read off the vertical force: issue 10's step saturates the rotors from its first tick, before the
thrust-scale observer kappa_hat (observer.py) has seen the vehicle unsaturated, and a heavy vehicle and a weak one then
give the same shortfall (docs/control.md 11.14). The attitude tells them apart: where the rotors the mixer raises for
the torque are clipped, the attitude does not follow its reference (seed 90210, saturated ticks of the first second:
max(|s2|, |s4|) median 0.23-0.66 rad/s on the weakest rotors, 0.001-0.04 on heavy vehicles with strong rotors). So the
estimate q = w_hat / w_max (start 1: the model's ceiling) comes down, on a tick whose mix at w_hat had a rotor at w_hat,
by

    dq = - dt RATE max(s_att - S_DEAD, 0),   s_att = max(|s2|, |s4|) of the last tick [rad/s],   q >= c,

and is otherwise held: one-sided (it only comes down, and only while the rotors sit at the ceiling the mixer believes:
a vehicle that never saturates, or whose attitude follows at the ceiling, keeps w_max), and floored (a gust or a
manoeuvre read as a clip cannot take it below c w_max). Once w_hat is at or below the real ceiling the mixer keeps
the torque, the attitude follows and q stops: it approaches the truth from above, and learns only as much as the clip
costs in torque. The torques and thrust are mixed at w_hat (core/mixer.py's attitude priority: the collective gives
way to roll/pitch) and sent as the wrench of those rotor speeds, which the model's mixer downstream gives back. The
thrust observer is told the collective asked before the mix (as with the model's mixer: kappa_hat takes in the cut).
Output "wrench" only (an autopilot mixes the attitude/rates outputs itself). Floats or (N,) arrays.
"""
from __future__ import annotations

import dataclasses

from quadlink.core.mixer import mix

SAT = 0.999          # a rotor asked for at least this share of the learned ceiling's W = w^2 counts as saturated
S_DEAD = 0.2         # attitude sliding variable max(|s2|, |s4|) [rad/s] the learning ignores (tracking at the ceiling)
RATE = 0.5           # w_hat / w_max comes down at RATE (s_att - S_DEAD) per second [1/(rad/s) / s]


def setup(ctl, g) -> None:
    """ctl.rotor_ceiling: c (None: off -- c = 0, no observer, or an output the vehicle mixes itself)."""
    c = g.rotor_ceiling_floor_fraction
    off = (isinstance(c, float) and c == 0.0) or not ctl.observe or ctl.output != "wrench"
    ctl.rotor_ceiling = None if off else c
    ctl.rotor_q = 1.0              # w_hat / w_max
    ctl.rotor_sat = False          # the last tick asked a rotor for the learned ceiling


def observe(ctl, kappa):
    """Before the position loop: w_hat comes down while the rotors sit at it and the attitude does not follow (module
    docstring); returns kappa unchanged."""
    c = ctl.rotor_ceiling
    if c is None:
        return kappa
    ops = ctl.ops
    s_att = ops.maximum(ops.fabs(ctl.s[0]), ops.fabs(ctl.s[1]))      # last tick's s2, s4 [rad/s]
    drop = ctl.dt * RATE * ops.maximum(s_att - S_DEAD, 0.0)
    ctl.rotor_q = ops.maximum(ops.where(ctl.rotor_sat, ctl.rotor_q - drop, ctl.rotor_q), c)
    return kappa


def mixed(ctl, u):
    """(U1..U4) -> the wrench of the rotor speeds mixed at the learned ceiling (module docstring); u when off."""
    if ctl.rotor_ceiling is None:
        return u
    ops, c = ctl.ops, ctl.c
    w_hat = c.omega_max_rad_s * ctl.rotor_q
    w = mix(u[0], u[1], u[2], u[3], dataclasses.replace(c, omega_max_rad_s=w_hat), "attitude_priority", ops)
    w1, w2, w3, w4 = (x * x for x in w)
    b, bl, d = c.thrust_coeff_N_s2, c.thrust_coeff_N_s2 * c.arm_length_m, c.drag_coeff_N_m_s2
    top = ops.maximum(ops.maximum(w1, w2), ops.maximum(w3, w4))
    ctl.rotor_sat = top >= SAT * w_hat * w_hat
    u1 = b * (w1 + w2 + w3 + w4)
    return (u1, bl * (w4 - w2), bl * (w3 - w1), d * (w1 + w3 - w2 - w4))
