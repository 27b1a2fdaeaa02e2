"""The speed a held tilt rate takes off beyond the plan's braking, and the way the vehicle falls behind by it
(issue 14, session 16: the rates output's freeze hold bounds; offboard/heldrates.py's _speed_rate_bound).

A body rate held through a freeze of quadlink tilts the thrust at that rate until the resume: along a direction
the acceleration is a(t) = g tan(theta(t)), theta(t) = theta0 + w t (clipped at theta_cap), and after the resume
it turns back to level over the reaction lag L (a(s) = a_T (1 - s / L), as braking.held_rate_back_m). The stop and
way-back bounds (braking.py) judge where that leaves the vehicle against the target; they do not judge the speed
it takes off on the way. A braking rate held from a braking onset at speed decelerates far harder than the plan
does (its braking curve counts on b): measured (session 15, ArduPilot rates (10, -10, -10), --xy-predictor 2.5,
a 0.6 s freeze at 0.4 of the step) q -1.13 rad/s held took v_x 3.57 -> 1.91 m/s in the hold and on to 0.47 m/s in
the turn-back, while z climbed on: x/y fell ~1 m behind and the flight ended 1.50 m off its 3-D path.

What the plan would have done: at most the braking b (the reference's curve) and at most the acceleration a_hi
toward the target. The speed the held rate takes off (or adds) beyond that range is the deficit

    dv(t) = integral_0^t [a(s) - clip(a(s), -b, a_hi)] ds

closed form in the hold (the log-cos integral: integral g tan(theta0 + w s) ds = (g / w) ln(cos theta0 / cos theta(t))),
and in the turn-back (a linear ramp). The way it falls behind (or runs ahead) is e = integral dv dt (Simpson's rule
on the closed-form dv over the hold, closed form over the turn-back), and after the turn-back the recovery needs
dv |dv| / (2 a_re) more to take the difference back at a_re. Counted from where the vehicle is against its reference
now (e0 ahead, dv0 faster: a recovery restarted faster than it can brake may take off more speed than the plan does),
what the x/y axis is off its reference:

    e' = e0 + dv0 (T + L) + e(T + L),   dv' = dv0 + dv(T + L),   E = max(|e'|, |e' + dv' |dv'| / (2 a_re)|).

The bound (heldrates._speed_rate_bound, `fly --freeze-speed-bound`, default off) keeps E, times the share of the path's
direction that is not horizontal, within the margin: a lag along a level path stays on it. With the switch the way back
of a braking rate (heldrates._braking_rate_bound) is also judged at the vertical force held, g + az_sent: braking a
climb holds ~0.5 g (ArduPilot rates (3, -2, -4) frozen 0.6 s at 0.35: the recovery's braking tilt was held at -15.5 deg
against the -19 ... -29 deg it asked, x/y overshoot 8.5 / 9.1 %).
"""
from __future__ import annotations

import math

_N_SIMPSON = 16        # Simpson intervals over the hold (even)


def _hold_excess_dv(theta0: float, w: float, t: float, g: float, lo: float, hi: float, cap: float) -> float:
    """dv after t [s] of the hold (the module's integral), theta(s) = clip(theta0 + w s, -cap, cap)."""
    th_lo, th_hi = math.atan(lo / g), math.atan(hi / g)          # the tilts of the plan's range (lo < 0 < hi)

    def tilt(s):
        return min(max(theta0 + w * s, -cap), cap)

    def tan_int(s0, s1):                                          # integral of g tan(theta(s)) over [s0, s1]
        cuts = sorted(sc for sc in ((c - theta0) / w for c in (cap, -cap)) if s0 < sc < s1) if w != 0.0 else []
        total, a = 0.0, s0
        for b in (*cuts, s1):                                     # pieces on which theta is clipped or a line
            u = theta0 + w * 0.5 * (a + b)
            if w == 0.0 or abs(u) >= cap:
                total += g * math.tan(min(max(u, -cap), cap)) * (b - a)
            else:
                total += (g / w) * math.log(math.cos(theta0 + w * a) / math.cos(theta0 + w * b))
            a = b
        return total

    dv = 0.0
    # below the plan's braking (a < lo): the part a - lo; above its acceleration (a > hi): a - hi. theta is monotone
    # in s, so the part of [0, t] beyond a bound is one interval at its start or its end
    for th_b, below in ((th_lo, True), (th_hi, False)):
        def inside(s, th_b=th_b, below=below):
            return tilt(s) < th_b if below else tilt(s) > th_b
        if abs(th_b) >= cap:                                      # the clipped tilt never passes it
            continue
        sb = (th_b - theta0) / w if w != 0.0 else math.inf     # when theta crosses the bound
        if inside(0.0):
            s0, s1 = 0.0, (min(sb, t) if sb > 0.0 else t)
        elif 0.0 < sb < t:
            s0, s1 = sb, t
        else:
            continue
        dv += tan_int(s0, s1) - (lo if below else hi) * (s1 - s0)
    return dv


def held_rate_excess(theta0_rad: float, w_rad_s: float, hold_s: float, lag_s: float, g_m_s2: float,
                     brake_m_s2: float, accel_hi_m_s2: float, tilt_cap_rad: float,
                     g_back_m_s2: float | None = None) -> tuple:
    """(e [m], dv [m/s]): how far the held rate w leaves the vehicle behind (< 0) or ahead (> 0) of a plan that
    flies the same accelerations clipped to [-brake, accel_hi] (the module's integrals), and the speed difference,
    at the end of the turn-back (hold_s + lag_s after now). theta0: the tilt toward the direction now [rad] (the
    difference does not depend on the speed). g_m_s2: the vertical force held [m/s^2]; g_back_m_s2: the one in the
    turn-back after the resume (default the same)."""
    g, T, L = g_m_s2, hold_s, lag_s
    lo, hi, cap = -abs(brake_m_s2), abs(accel_hi_m_s2), tilt_cap_rad

    def dv_at(t):
        return _hold_excess_dv(theta0_rad, w_rad_s, t, g, lo, hi, cap)
    n = _N_SIMPSON
    h = T / n
    e = dv_at(0.0) + dv_at(T)
    for i in range(1, n):
        e += (4.0 if i % 2 else 2.0) * dv_at(i * h)
    e *= h / 3.0
    dv = dv_at(T)
    # the turn-back: a(s) = aT (1 - s / L); its excess beyond [lo, hi] while |a| is outside, a linear ramp
    th_T = min(max(theta0_rad + w_rad_s * T, -cap), cap)
    aT = (g if g_back_m_s2 is None else g_back_m_s2) * math.tan(th_T)
    if L > 0.0:
        lim = lo if aT < lo else (hi if aT > hi else None)
        if lim is None:
            e += dv * L
        else:
            sb = L * (1.0 - lim / aT)                     # where the ramp comes back inside the range
            # excess x(s) = aT (1 - s/L) - lim on [0, sb]: its integral and double integral
            d1 = (aT - lim) * sb - aT * sb * sb / (2.0 * L)
            e += dv * L + (aT - lim) * sb * sb / 2.0 - aT * sb ** 3 / (6.0 * L) + d1 * (L - sb)
            dv += d1
    return e, dv


def held_rate_lag_m(theta0_rad: float, w_rad_s: float, hold_s: float, lag_s: float, g_m_s2: float,
                    brake_m_s2: float, accel_hi_m_s2: float, tilt_cap_rad: float, reaccel_m_s2: float,
                    e0_m: float = 0.0, dv0_m_s: float = 0.0, g_back_m_s2: float | None = None) -> float:
    """E (module docstring): how far off its reference the held rate leaves this axis, at the end of the turn-back
    and once the recovery has taken the speed difference back at reaccel_m_s2 (the larger of the two). e0_m, dv0_m_s:
    where the vehicle is and how fast it goes relative to its reference now (> 0: ahead, faster): a vehicle ahead of
    a braking reference may take off more speed than the plan does (a recovery restarted faster than it can brake)."""
    e, dv = held_rate_excess(theta0_rad, w_rad_s, hold_s, lag_s, g_m_s2, brake_m_s2, accel_hi_m_s2,
                             tilt_cap_rad, g_back_m_s2)
    e += e0_m + dv0_m_s * (hold_s + lag_s)
    dv += dv0_m_s
    return max(abs(e), abs(e + dv * abs(dv) / (2.0 * reaccel_m_s2)))
