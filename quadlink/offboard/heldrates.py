"""The rates output's bounds on a roll/pitch rate held through a freeze of quadlink (issue 14): FreezeGovernor's
half for rate setpoints (offboard/freeze.py has the shaped references' half and the recovery).

A held body-rate setpoint integrates into attitude (both autopilots, and ArduPilot's input_quaternion also advances
an attitude target by its rate feed-forward every loop), so a rate is bounded by what holding it for the freeze
does: toward the target (its stop past the target, braking.held_rate_stop_m), away from it (its way back,
held_rate_back_m), across the path (held_rate_side_max), by what the tilt it carries beyond the tilt the position
loop asks does to the path over the hold and the turn-back after it (_excess_rate_bound: the lift-off freezes), and by
the tilt it reaches (tilt_safe). With `fly --freeze-speed-bound` (default off; offboard/heldspeed.py) also by the speed
a held braking rate takes off beyond the plan's braking where the path climbs or descends (_speed_rate_bound), and a
braking rate's way back is judged at the vertical force held (braking a climb holds ~0.5 g), not at g.
"""
from __future__ import annotations

import math
from typing import Any

from quadlink.offboard.braking import as_braking, bisect_limit, held_rate_back_m, held_rate_side_max, held_rate_stop_m
from quadlink.offboard.heldspeed import held_rate_lag_m

RATE_FLOOR_RAD_S = 0.05      # a rate bound never goes below this (the loop keeps some authority at the limit)
HELD_FORCE_FLOOR = 0.1       # x g: the least vertical force a braking bound counts (controller.py's floor)
_N_HOLD, _N_BACK = 8, 4      # _excess_rate_bound's integration steps over the hold and over the turn-back


def _toward(st, target_xy):
    """(distance [m], ex, ey world [m], ux, uy the unit vector toward the x/y target in the heading frame) at the
    measured state st, or None within 5 cm of the target (no direction to bound along)."""
    ex, ey = target_xy[0] - st[8], target_xy[1] - st[10]
    dist = math.hypot(ex, ey)
    if dist < 0.05:
        return None
    c, s = math.cos(st[4]), math.sin(st[4])
    return dist, ex, ey, (c * ex + s * ey) / dist, (-s * ex + c * ey) / dist


class HeldRateBounds:
    """Mixed into FreezeGovernor, which sets these in its __init__ (offboard/freeze.py)."""
    T: float                     # the hold [s] the stops are computed for
    hold_s: float                # the freeze a setpoint must be safe to hold [s]
    lag_xy_s: float              # reaction lag after the resume, x/y [s]
    margin_m: float              # the path criterion's margin [m]
    tilt_safe: float             # the tilt a held rate may reach [rad]
    _leg_xy: tuple               # the leg's x/y start [m] (paper frame)
    n_rate_limited: int
    n_side_limited: int
    _az_sent: float              # the vertical acceleration of the last setpoint [m/s^2] (clamp_command)
    lift_force_held: bool        # a held command is a held rate (False: RotorPy's held torque)
    _ctl: Any                    # the SMC cascade (its attitude_ref, position_ref, f_max, c: _excess_rate_bound)
    n_excess_limited: int        # ticks whose rate _excess_rate_bound cut
    speed_bound: bool            # _speed_rate_bound on (fly --freeze-speed-bound)
    n_speed_limited: int         # ticks whose braking rate _speed_rate_bound cut

    def rate_bound_xy(self, p: float, q: float, st, target_xy, b_m_s2):
        """(p, q) held safe for a freeze in the horizontal plane: the toward-target part (_toward_rate_bound), the
        speed a braking rate takes off (_speed_rate_bound, with the switch), then the part across the path
        (_side_rate_bound), then the tilt beyond the asked one (_excess_rate_bound)."""
        p, q = self._toward_rate_bound(p, q, st, target_xy, b_m_s2)
        if self.speed_bound:                            # heldspeed.py (fly --freeze-speed-bound, default off)
            p, q = self._speed_rate_bound(p, q, st, target_xy, b_m_s2)
        p, q = self._side_rate_bound(p, q, st, target_xy, b_m_s2)
        return self._excess_rate_bound(p, q, st, b_m_s2)

    def _excess_rate_bound(self, p: float, q: float, st, b_m_s2):
        """(p, q) scaled down (direction kept), while the climb's plan still accelerates upward, so that the tilt a
        freeze now would carry *beyond the tilt asked* moves the vehicle by at most the margin from where the unfrozen
        flight goes. The predicted motion of the held command: the tilt vector grows at (q, -p) for the hold T at the
        held specific force (the last setpoint's, clamp_command: ~1.5 g at lift-off), then turns back to level over the
        reaction lag at the force the recovery asks -- a climb still gathering speed restarts its z reference below the
        plan's speed and its z loop asks up to f_max while the tilt turns back (it did in every lift-off miss); only
        the tilt beyond tp = max(|attitude_ref|, the plan's acceleration's tilt, |measured tilt|) counts, clipped to tp
        along its own direction (horizontal and vertical parts). Its way e, its speed u at the end:
        |e| + |u| L + |u|^2 / (2 b) <= margin (u is not braked at once: the recovery restarts the references at the
        measured speed and keeps it over the lag). Elsewhere (no climb gathering speed: no ceiling in the turn-back)
        the toward / side / braking bounds are the whole story; there this one also slowed every nominal tilt
        change (the vehicle's x/y acceleration 80-100 ms behind its reference on PX4 / ArduPilot rates (3, -2, -4)).
        A rate loop's held rate only: off through RotorPy's inversion (lift_force_held False, below).
        Why: the toward-target bound only asks the held rate to stop short of the target + margin, which from a lift-off
        toward a 14 m diagonal target allows everything, while the path climbs first. A 0.6 s freeze 0.2 s after the
        step of ArduPilot's rates (10, -10, -10) held p/q -1.04/+1.04 rad/s from the ground: 59 deg and 4.6 m/s
        sideways at the resume, then the turn-back at the z loop's U1 ceiling took it to 10 m/s sideways, 6.1 m off
        the path (docs/flying-real-vehicles.md 11). The cost: the lift-off tilt-up is slower (tests/
        test_rates_reference_lag.py judges the alignment after the climb's acceleration)."""
        ctl = self._ctl
        # not through RotorPy's torque-law inversion (lift_force_held False: a held command is a held torque, as for the
        # held-force term): there the slower lift-off tilt-up cost its rates turn NED (3, -2, -4) @ -135 y 1.92 -> 2.08 x
        # offline, past its 2 x (tests/test_yaw_authority.py)
        if not self.lift_force_held or (p == 0.0 and q == 0.0) or ctl.position_ref[8] <= 0.0:
            return p, q
        T, L, g = self.T, self.lag_xy_s, ctl.c.gravity_m_s2
        ar, pr = ctl.attitude_ref, ctl.position_ref
        # the tilt asked: the filtered command's, the plan's (its undelayed acceleration, ahead of the command: a
        # nominal tilt-up stays within it), or the vehicle's own
        t_plan = math.atan2(math.hypot(pr[2], pr[5]), max(g + pr[8], 0.1))
        tp = max(math.hypot(ar[0], ar[1]), t_plan, math.hypot(st[0], st[2]))
        f = max(g + self._az_sent, 0.0) / max(math.cos(st[0]) * math.cos(st[2]), 0.1)
        # after the resume a climb that is still gathering speed restarts its z reference below the plan's speed, and its z
        # loop asks up to the ceiling while the tilt turns back (every lift-off miss); elsewhere the held force
        f_rec = max(f, ctl.f_max)
        t0x, t0y = st[2], -st[0]                        # tilt vector toward +x / +y of the heading frame
        b = as_braking(b_m_s2).a1
        sin_tp, cos_tp = math.sin(tp), math.cos(tp)

        def excess(tx, ty, ff):                         # the acceleration of the tilt beyond tp (clipped along it)
            tn = math.hypot(tx, ty)
            if tn <= tp:
                return 0.0, 0.0, 0.0
            k = ff * (math.sin(tn) - sin_tp) / tn
            return k * tx, k * ty, ff * (math.cos(tn) - cos_tp)

        def dev(k):
            wx, wy = k * q, -k * p
            ex = ey = ez = ux = uy = uz = 0.0
            txT, tyT = t0x + wx * T, t0y + wy * T
            for i in range(_N_HOLD + _N_BACK):
                if i < _N_HOLD:                         # the hold (midpoint steps)
                    tm, dt = (i + 0.5) * T / _N_HOLD, T / _N_HOLD
                    ax, ay, az = excess(t0x + wx * tm, t0y + wy * tm, f)
                else:                                   # the turn-back to level over the reaction lag
                    u, dt = 1.0 - (i - _N_HOLD + 0.5) / _N_BACK, L / _N_BACK
                    ax, ay, az = excess(txT * u, tyT * u, f_rec)
                ex += (ux + 0.5 * ax * dt) * dt
                ey += (uy + 0.5 * ay * dt) * dt
                ez += (uz + 0.5 * az * dt) * dt
                ux, uy, uz = ux + ax * dt, uy + ay * dt, uz + az * dt
            un = math.sqrt(ux * ux + uy * uy + uz * uz)
            return math.sqrt(ex * ex + ey * ey + ez * ez) + un * L + un * un / (2.0 * b)
        m = self.margin_m
        if dev(1.0) <= m:
            return p, q
        # dev(0) = 0 (the tilt held stays within tp) and dev grows with the part of the rate that tilts further
        k = bisect_limit(lambda kk: dev(kk) <= m, 0.0, 1.0, steps=14)
        self.n_excess_limited += 1
        return p * k, q * k

    def _held_force(self, g0: float) -> float:
        """The vertical specific force a freeze now would hold [m/s^2]: g + the last setpoint's vertical acceleration
        (clamp_command), at least HELD_FORCE_FLOOR g (braking a climb holds ~0.5 g, down to no thrust)."""
        return max(g0 + self._az_sent, HELD_FORCE_FLOOR * g0)

    def _speed_rate_bound(self, p: float, q: float, st, target_xy, b_m_s2):
        """(p, q) with the braking part (the toward-target tilt rate w < 0) cut so that the speed a freeze now would
        take off beyond the plan's braking b (heldspeed.held_rate_lag_m: the hold at the vertical force held, the
        turn-back over the reaction lag, the recovery taking the difference back at b), counted from where the vehicle
        is and how fast it goes against its reference, leaves the x/y axis at most the margin off the path. The lag
        counts through the part of the path's direction that is not horizontal, sqrt(1 - c^2), c the cosine between
        the horizontal direction to the target and the reference's velocity (the 3-D direction to the target when the
        reference is slow): a lag along a level path stays on it, off a climbing one it leaves the path. Measured without it (session 15): a held q -1.13 rad/s at the braking onset of ArduPilot's
        rates (10, -10, -10) took v_x 3.57 -> 1.91 m/s in the hold and to 0.47 in the turn-back while z climbed on,
        1.50 m off the path. A rate is never cut below what the tilt held alone leaves (the rate does not make it worse)."""
        # a rate loop's held rate only: through RotorPy's torque-law inversion (lift_force_held False) a held command is
        # a held torque, and there the bound made its rates turn NED (3, -2, -4) @ -135 frozen 0.6 s at 0.5 worse
        # (1.03 -> 1.53 m off the path, session 16)
        if not self.lift_force_held:
            return p, q
        g0 = self._ctl.c.gravity_m_s2
        # the tilt takes off speed at the vertical force held (braking a climb holds ~0.5 g, down to no thrust), and
        # after the resume at least at g (the z loop asks for the weight again)
        g = self._held_force(g0)
        g_back = max(g, g0)
        tw = _toward(st, target_xy)
        if tw is None:
            return p, q
        dist, ex, ey, ux, uy = tw
        w = q * ux - p * uy
        if w >= 0.0:
            return p, q
        pr = self._ctl.position_ref
        vr = math.sqrt(pr[1] * pr[1] + pr[4] * pr[4] + pr[7] * pr[7])
        if vr > 0.3:
            cos_h = (ex * pr[1] + ey * pr[4]) / (dist * vr)
        else:
            cos_h = dist / math.hypot(dist, self._ctl.target[2] - st[6])
        k = math.sqrt(max(1.0 - cos_h * cos_h, 0.0))
        if k == 0.0:
            return p, q
        tt, tp = math.tan(st[2]), math.tan(st[0])
        th0 = math.atan(tt * ux - tp * uy)
        b = as_braking(b_m_s2).a1
        hi = max(self._ctl.shape_xy.a_max, b)
        cap = math.atan(math.sqrt(2.0) * math.tan(self.tilt_safe))
        T, L, m = self.T, self.lag_xy_s, self.margin_m
        # where the vehicle is and how fast it goes against its reference, along the direction to the target
        e0 = ((st[8] - pr[0]) * ex + (st[10] - pr[3]) * ey) / dist
        dv0 = ((st[9] - pr[1]) * ex + (st[11] - pr[4]) * ey) / dist

        def off(wr):
            return k * held_rate_lag_m(th0, wr, T, L, g, b, hi, cap, b, e0, dv0, g_back)
        # a rate may not leave it farther off than the margin, or than the tilt alone does: off() is V-shaped in the
        # rate (a vehicle ahead of its reference first comes back to it), so this is one interval [w_min, 0]
        m = max(m, off(0.0))
        if off(w) <= m:
            return p, q
        w_min = bisect_limit(lambda wr: off(wr) <= m, 0.0, w)
        self.n_speed_limited += 1
        return p + (w - w_min) * uy, q - (w - w_min) * ux

    def _side_rate_bound(self, p: float, q: float, st, target_xy, b_m_s2):
        """(p, q) with the part that turns the thrust *across* the path cut so that its sideways way
        (braking.held_rate_side_max) stays within the margin: the path criterion is a distance from the path.
        Before, only tilt_safe (45 deg) bounded it: a 0.6 s freeze in a small climb's 169 deg turn (PX4 rates, NED
        (0.02, -0.07, -0.50) @ -169) held ~0.55 rad/s of roll into a 19 deg bank, 1.10 m beside the path. A rate
        against a sideways drift counts the way it carries the vehicle back across."""
        g = self._ctl.c.gravity_m_s2                    # the airframe's [m/s^2]
        ex, ey = target_xy[0] - st[8], target_xy[1] - st[10]
        dist = math.hypot(ex, ey)
        c, s = math.cos(st[4]), math.sin(st[4])
        if dist < 0.05:
            # at the target the path's direction is the leg's (a rate along it brakes back along the path or passes
            # the end, as the toward-target bounds leave it); on a leg shorter than the margin the path is all but
            # vertical, and any horizontal way leaves it: the rate's own direction
            lx, ly = target_xy[0] - self._leg_xy[0], target_xy[1] - self._leg_xy[1]
            leg = math.hypot(lx, ly)
            if leg >= self.margin_m:
                ex, ey, dist = lx, ly, leg
            else:
                rn = math.hypot(q, p)
                if rn == 0.0:
                    return p, q
                ex, ey, dist = s * q - c * p, -c * q - s * p, rn            # so that n is the rate's own direction
        nx, ny = (s * ex - c * ey) / dist, (c * ex + s * ey) / dist           # across the path, heading frame
        w = q * nx - p * ny
        if w < 0.0:
            nx, ny, w = -nx, -ny, -w
        if w == 0.0:
            return p, q
        tt, tp = math.tan(st[2]), math.tan(st[0])
        v_n = (c * st[9] + s * st[11]) * nx + (-s * st[9] + c * st[11]) * ny
        w_max = held_rate_side_max(v_n, g * (tt * nx - tp * ny), w, self.T, self.lag_xy_s, b_m_s2, self.margin_m)
        if w_max >= w:
            return p, q
        self.n_side_limited += 1
        return p + (w - w_max) * ny, q - (w - w_max) * nx

    def _toward_rate_bound(self, p: float, q: float, st, target_xy, b_m_s2):
        """(p, q) with the part that turns the thrust *toward the target* limited: held for the freeze, a roll or
        pitch rate ramps the horizontal acceleration by g sec^2(tilt) x rate per second. w (the toward-target tilt
        rate) is cut to the largest one whose stop (held_rate_stop_m: the ramp through the hold, the tilt turned
        back over the reaction lag, then braking) ends within the margin past the target at the measured distance,
        speed and tilt (a0: the toward-target acceleration of st's tilt). Before, the acceleration held *on
        average* was judged as if it stopped at the resume: a 1.1 rad/s pitch rate held from a 7 deg lift-off tilt
        was allowed, reached 25 deg and went on accelerating while ArduPilot turned it back (0.95 m past the
        (3, -2, -4) target). Rates that turn away from the target (braking): _braking_rate_bound, their way back.
        The horizontal acceleration per unit tan(tilt) is the vertical force held (the last setpoint's, clamp_command),
        not g: a lift-off holds ~1.5 g."""
        # (a held rate setpoint of an autopilot's rate loop; through RotorPy's torque-law inversion, ratecmd.py, a held
        # command is a held torque, and there the lift-off term cost its rates turn NED (3, -2, -4) @ -135 y 1.92 ->
        # 2.04 x offline, past its 2 x: lift_force_held False, phases.make_freeze_governor)
        g0 = self._ctl.c.gravity_m_s2                   # the airframe's [m/s^2]
        g = max(g0, g0 + self._az_sent) if self.lift_force_held else g0
        tw = _toward(st, target_xy)
        if tw is None:
            return p, q
        dist, ex, ey, ux, uy = tw
        v_t = (st[9] * ex + st[11] * ey) / dist
        # heading frame: a_x = g tan(theta), a_y = -g tan(phi) (controller.update_position's inversion)
        tt, tp = math.tan(st[2]), math.tan(st[0])
        a0 = g * (tt * ux - tp * uy)
        w = q * ux - p * uy
        sec2 = 1.0 + tt * tt + tp * tp                  # d tan / d angle at the measured tilt
        room = dist + self.margin_m
        T, L = self.T, self.lag_xy_s
        if w < 0.0:
            if self.speed_bound and self.lift_force_held:
                # a braking tilt decelerates at the vertical force held, g + az_sent, not at max(g, that): braking a
                # climb holds ~0.5 g, and counted at g the way back forbade the tilt the braking needed (heldspeed.py)
                gb = self._held_force(g0)
                return self._braking_rate_bound(p, q, w, ux, uy, v_t, gb * (tt * ux - tp * uy), gb * sec2, b_m_s2,
                                                max(gb, g0) / gb)
            return self._braking_rate_bound(p, q, w, ux, uy, v_t, a0, g * sec2, b_m_s2)
        if w == 0.0:
            return p, q

        def stop(wr):
            return held_rate_stop_m(v_t, a0, g * sec2 * wr, T, L, b_m_s2)
        if stop(w) <= room:
            return p, q
        # stop() grows with the rate: the largest one that stops within the room (0 if even none does)
        w_max = 0.0 if stop(0.0) > room else bisect_limit(lambda wr: stop(wr) <= room, 0.0, w)
        if w > w_max:
            p, q = p + (w - w_max) * uy, q - (w - w_max) * ux
            self.n_rate_limited += 1
        return p, q

    def _braking_rate_bound(self, p, q, w, ux, uy, v_t, a0, g_sec2, b_m_s2, back_scale=1.0):
        """rate_bound_xy's other side: a rate w < 0 that turns the thrust *away* from the target (braking), held for
        the freeze, ramps the braking by g sec^2 |w| per second; at a braking onset from a modest speed the vehicle
        stops, turns round and is carried back while the tilt is turned back (a 0.6 s freeze of ArduPilot's rates
        10 m step: 50 deg back, 1.46 m behind the path; docs/history/flying-real-vehicles-sessions.md 11.7). w is raised to the most
        negative rate whose way back (braking.held_rate_back_m) stays within the margin; 0 if the tilt alone
        already carries it back further (the rate does not make it worse)."""
        T, L, m = self.T, self.lag_xy_s, self.margin_m

        def back(wr):
            return held_rate_back_m(v_t, a0, g_sec2 * wr, T, L, b_m_s2, back_scale)
        if back(w) <= m:
            return p, q
        # back() grows with the braking rate: the most negative one whose way back stays within the margin
        w_min = 0.0 if back(0.0) > m else bisect_limit(lambda wr: back(wr) <= m, 0.0, w)
        self.n_rate_limited += 1
        return p + (w - w_min) * uy, q - (w - w_min) * ux

    def rate_bound(self, p: float, q: float, phi: float, theta: float):
        """(p, q) clipped so that p held for hold_s keeps |phi| <= tilt_safe, q likewise for theta."""
        T, lim = self.hold_s, self.tilt_safe
        lo_p, hi_p = (-lim - phi) / T, (lim - phi) / T
        lo_q, hi_q = (-lim - theta) / T, (lim - theta) / T
        f = RATE_FLOOR_RAD_S
        return (min(max(p, min(lo_p, -f)), max(hi_p, f)), min(max(q, min(lo_q, -f)), max(hi_q, f)))
