"""The tilt command held while the collective asked is low (issue 10's overshoot tail, kind C) [ours].

The position loop turns the horizontal acceleration it wants into a tilt at the vertical specific force the z law
asks, f_z = g + a_z. When the z law brakes hard (a climb's stop, a vehicle above its reference) f_z is small and the
tilt command is tilt_max in the direction of whatever the x/y loop wants: it swings with every change of that
direction, while the thrust it would tilt is almost nothing. The swing is not free. The roll/pitch torques it asks
for are paid by an attitude-priority mixer (PX4's, core/mixer.py) by raising the collective above the U1 asked:
measured (123#623 of issue 10's Monte Carlo, 0.47 kg, T/W 2.36, 19 ms motors, S8_R0): U1 asked 0 for 0.75 s, the
rotors at 3-6.4 N (hover 4.6 N), so the vehicle cannot brake its climb (z 4.9 % past its target) and that thrust
points along a tilt the x/y loop never counted on (y 5.3 % past).

With tilt_hold_thrust_fraction = c > 0, while f_z < c g the attitude command keeps last tick's roll and pitch (the
yaw command passes): the tilt it holds was chosen when the thrust still counted, the torque demand is only what
holding it takes, and the rotors give the collective the z law asked. Why holding is right: the horizontal force
of a tilt is f_z sin(tilt) per unit mass, so at f_z < c g a radian of tilt buys at most c g of acceleration the
x/y loop could use, while moving it costs the full roll/pitch torque, which the mixer takes out of the braking.

A hold ends when f_z comes back to c g, and lasts at most HOLD_MAX_S: a long phase below the band (a strong updraft,
a feedback that keeps the collective low) then gets the command as before until f_z is back in the band, so a tilt
cannot be held while the held thrust's small horizontal force adds up. Measured (issue 10's Monte Carlo, seeds 42,
123, 31337, S8_R0 + xy_brake_plan_hold 1 + lambda 0.9, c = 0.3): 42-44 % of the runs hold at some tick, the longest
hold of a run p50 0.05-0.07 s, p99 0.28 s, max 0.33 s -- the bound never binds there. A new target or a restart
holds nothing on its first tick. 0 = off: the command as before, bit for bit. Floats or (N,) arrays with per-vehicle
gains.
"""
from __future__ import annotations

HOLD_MAX_S = 0.5        # the longest hold [s]: > the population's longest (0.33 s), << a descent


def hold_tilt(ctl, g, phi_c, th_c, fz_asked):
    """(phi_c, th_c) [rad], held at last tick's while fz_asked [m/s^2] (g + a_z of the z law) < the field x g, for
    at most HOLD_MAX_S in a row."""
    c = g.tilt_hold_thrust_fraction
    if isinstance(c, float) and c == 0.0:
        return phi_c, th_c
    ops = ctl.ops
    low = (c > 0.0) & (fz_asked < c * ctl.c.gravity_m_s2)      # per vehicle: 0 = off in a batch too
    prev = getattr(ctl, "tilt_held", None)
    if prev is None or getattr(ctl, "tilt_held_target", None) is not ctl.target:
        ctl.tilt_low_s = 0.0 * fz_asked
    else:
        ctl.tilt_low_s = ops.where(low, ctl.tilt_low_s + ctl.dt, 0.0 * fz_asked)    # time below the band so far
        hold = low & (ctl.tilt_low_s <= HOLD_MAX_S)
        phi_c, th_c = ops.where(hold, prev[0], phi_c), ops.where(hold, prev[1], th_c)
    ctl.tilt_held, ctl.tilt_held_target = (phi_c, th_c), ctl.target
    return phi_c, th_c
