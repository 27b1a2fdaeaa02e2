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

The x/y feedback's delay follows the fade (FadingDelay): xy_feedback_delay_s was lowered by about the lead because the
lead cuts the filter's lag, but where the lead fades out (a descent, a climb's braking) the lag is the full 2 zeta / wn
again, so the delay is xy_feedback_delay_s + lambda (1 - fade): the configured delay at full lead, + lambda with none
(measured: with a fixed 0.08 s, S7_D overshot (0.2, -0.6, -4.6) by 10.5 %, 2.7 % with this). Not while the vertical
reference climbs: the longer delay in a climb's braking cost the nominal [10, 10, 10] x 0.03 s (1.32 vs 1.30x; the x/y
reference still cruises there, and a delay that shrinks again moves its delayed copy ahead by v x the change). The
fractional part of a tick is read by linear interpolation between the two taps around it, so the delay varies smoothly.

Floats and (N,) arrays (per-vehicle leads in a batch) alike.
"""
from __future__ import annotations

import math

import numpy as np

from quadlink.control import preview
from quadlink.core.ops import SCALAR

# the lead fades in between these shares of g of the vertical reference's specific force (module docstring)
LEAD_FADE_G = (0.8, 1.0)


def setup(ctl, g) -> None:
    """ctl.att_lead: the lead [s] (None = off); the previous tick's feedforward tilt; the tilt limit [rad]."""
    k = g.attitude_lead_s
    # off without the jerk filter: the raw shapers' acceleration steps, and the rate of its tilt would be an impulse
    ctl.att_lead = None if (isinstance(k, float) and k == 0.0) or ctl.shape_xy.smooth_x is None else k
    if ctl.att_lead is not None:             # the x/y feedback's delay follows the fade (module docstring)
        d = g.xy_feedback_delay_s / ctl.dt
        ctl.delay_xy = (FadingDelay(d, k / ctl.dt, ctl.ops), FadingDelay(d, k / ctl.dt, ctl.ops))
    ctl.ff_tilt_prev = None
    preview.setup(ctl, g)                    # the plans' pre-roll at a start (preview_z_s, preview_xy_s; 0 = off)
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


def delay_extra_ticks(ctl, azr):
    """The x/y feedback delay's part that follows the fade [ticks]: lambda (1 - fade) / dt (module docstring), 0 while
    the vertical reference climbs (v_z,ref > 0: its braking keeps the configured delay)."""
    ops, gz = ctl.ops, ctl.c.gravity_m_s2
    e = ctl.att_lead * (1.0 - fade(ops, ops.maximum(gz + azr, 0.1 * gz), gz)) / ctl.dt
    return ops.where(ctl.shape_z.v > 0.0, 0.0, e)


def delayed_xy(ctl, rx, vxr, ry, vyr, azr):
    """((x, v_x), (y, v_y)) of the x/y reference for the feedback: delayed by xy_feedback_delay_s, + the faded part of
    the lead while one is on."""
    if ctl.shape_xy.preroll_out is not None:      # a start's pre-roll (preview.py) fills the delay lines first
        preview.feed_delay(ctl)
    dx, dy = ctl.delay_xy
    if ctl.att_lead is None:
        return dx.step(rx, vxr), dy.step(ry, vyr)
    e = delay_extra_ticks(ctl, azr)
    return dx.step(rx, vxr, e), dy.step(ry, vyr, e)


class FadingDelay:
    """(r, v) of n0 + e ticks ago: n0 rounded to whole ticks (as reference.DelayLine: e = 0 reads exactly its value),
    e in [0, e_max] fractional, read by linear interpolation between the taps floor(n) and floor(n) + 1. With array ops
    (a batch) n0, e_max, e, r and v may be (N,) arrays (per-vehicle values): the buffer is sized at reset()."""

    def __init__(self, n0, e_max, ops=SCALAR):
        self.scalar = ops is SCALAR
        self.n0 = np.maximum(np.round(np.asarray(n0, dtype=float)), 0.0)
        self.e_max = np.maximum(np.asarray(e_max, dtype=float), 0.0)
        self.size = int(math.floor(float(np.max(self.n0 + self.e_max)))) + 2
        if self.scalar:
            self.n0, self.e_max = float(self.n0), float(self.e_max)
        self.reset(0.0, 0.0)

    def reset(self, r, v):
        if self.scalar:
            self.buf_r, self.buf_v = [r] * self.size, [v] * self.size
        else:
            n = max(np.size(r), np.size(v), np.size(self.n0), np.size(self.e_max))
            self.nb, self.eb = np.broadcast_to(self.n0, (n,)), np.broadcast_to(self.e_max, (n,))
            self.cols = np.arange(n)
            shape = (self.size, n)
            self.buf_r, self.buf_v = np.broadcast_to(r, shape).copy(), np.broadcast_to(v, shape).copy()
        self.i = 0

    def step(self, r, v, e=0.0):
        i, size = self.i, self.size
        self.buf_r[i], self.buf_v[i] = r, v
        self.i = i + 1 if i + 1 < size else 0
        if self.scalar:
            n = self.n0 + min(max(e, 0.0), self.e_max)
            k = math.floor(n)
            f = n - k
            a = (i - k) % size
            b = (a - 1) % size
            return (self.buf_r[a] * (1.0 - f) + self.buf_r[b] * f, self.buf_v[a] * (1.0 - f) + self.buf_v[b] * f)
        n = self.nb + np.clip(e, 0.0, self.eb)
        k = np.floor(n)
        f = n - k
        a = (i - k.astype(int)) % size
        b = (a - 1) % size
        c = self.cols
        return (self.buf_r[a, c] * (1.0 - f) + self.buf_r[b, c] * f,
                self.buf_v[a, c] * (1.0 - f) + self.buf_v[b, c] * f)
