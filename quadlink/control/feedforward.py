"""The attitude command filter's lag, compensated for the feedforward's tilt (`attitude_lead_s`) [ours].

The position loop's attitude command (phi_c, theta_c) passes a critically damped second-order command filter
(reference.CommandFilter, r'' = wn^2 (c - r) - 2 zeta wn r') before the attitude SMC tracks it; a ramp c = w t comes out
2 zeta / wn late (16 rad/s: 0.125 s), so the vehicle realises the x/y reference's acceleration that late and
`xy_feedback_delay_s` lets the feedback accept it -- the vehicle follows the reference of 2/wn ago, and that delay is
settling time. The filter is linear: fed c + lambda c', its output is r_c + lambda r_c' (the filtered command and
lambda x its filtered rate), and for a ramp the lag becomes 2 zeta / wn - lambda, i.e. 0 at lambda = 2 zeta / wn. The
rate used is that of the tilt the *references* alone ask for,

    theta_ff = atan2(a_x,ref', g + a_z,ref),  phi_ff = asin(-a_y,ref' / |(a_x,ref', a_y,ref', g + a_z,ref)|)

(heading frame; one-tick difference): the jerk filter makes it a smooth signal (the references' acceleration is
piecewise linear), never the feedback's switching; without the jerk filter (jerk_filter_s = 0) the lead is off. What this asks of the vehicle: the filter's angular acceleration
grows by wn^2 lambda Delta(theta_ff') where the feedforward's tilt rate changes -- a torque differential, which the
mixer has only while the collective is well above zero (docs/control.md 4: the 300 % overshoot came from a tilt reversal
at low thrust). So the lead is faded in with the vertical reference's specific force, 0 below 0.8 g, full at and above
g (descents and the braking of a climb keep the plain command; measured: without the fade (4, 0, -8) and
(-0.2, -1.7, -3.0) overshoot 18-33 %, with it <= 1 %), and the led command is clipped at tilt_max (the vehicle's cone).
With no feedforward (hover, a step's end) the lead is 0: the command and its closed-loop behaviour are the plain ones.

Floats and (N,) arrays (per-vehicle leads in a batch) alike.
"""
from __future__ import annotations

import math

# the lead fades in between these shares of g of the vertical reference's specific force (module docstring)
LEAD_FADE_G = (0.8, 1.0)


def setup(ctl, g) -> None:
    """ctl.att_lead: the lead [s] (None = off); the previous tick's feedforward tilt; the tilt limit [rad]."""
    k = g.attitude_lead_s
    # off without the jerk filter: the raw shapers' acceleration steps, and the rate of its tilt would be an impulse
    ctl.att_lead = None if (isinstance(k, float) and k == 0.0) or ctl.shape_xy.smooth_x is None else k
    ctl.ff_tilt_prev = None
    t = g.tilt_max_deg
    ctl.tilt_lim_rad = math.radians(t) if isinstance(t, float) else t * (math.pi / 180.0)


def feedforward_tilt(ops, axr, ayr, fz, cpsi, spsi):
    """(phi_ff, theta_ff) [rad] of the references' acceleration alone (heading frame, the exact inversion of eq 15)."""
    axb, ayb = cpsi * axr + spsi * ayr, -spsi * axr + cpsi * ayr
    fn = ops.sqrt(axb * axb + ayb * ayb + fz * fz)
    return ops.asin(ops.clip(-ayb / fn, -1.0, 1.0)), ops.atan2(axb, fz)


def fade(ops, fz, gz):
    """0 below LEAD_FADE_G[0] g, 1 from LEAD_FADE_G[1] g on, linear between."""
    lo, hi = LEAD_FADE_G
    return ops.clip((fz - lo * gz) / ((hi - lo) * gz), 0.0, 1.0)


def tilt_lead(ctl, phi_c, th_c, axr, ayr, azr, cpsi, spsi):
    """The attitude command with the lead (module docstring): + lambda x the feedforward tilt's rate, faded with the
    vertical reference's specific force, clipped at tilt_max; as is when off (and on the first tick)."""
    k = ctl.att_lead
    if k is None:
        return phi_c, th_c
    ops, gz = ctl.ops, ctl.c.gravity_m_s2
    fz = ops.maximum(gz + azr, 0.1 * gz)
    phi_f, th_f = feedforward_tilt(ops, axr, ayr, fz, cpsi, spsi)
    prev, ctl.ff_tilt_prev = ctl.ff_tilt_prev, (phi_f, th_f)
    if prev is None:
        return phi_c, th_c
    w = k * fade(ops, fz, gz) / ctl.dt
    lim = ctl.tilt_lim_rad
    return (ops.clip(phi_c + w * (phi_f - prev[0]), -lim, lim), ops.clip(th_c + w * (th_f - prev[1]), -lim, lim))
