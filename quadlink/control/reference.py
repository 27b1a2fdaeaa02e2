"""Reference generation [ours]: the step shapers for (x_d, y_d) and z_d and the attitude command filter.

The paper feeds a raw step to laws that need the reference's derivatives, and its altitude surface asks for
z_dot = alpha7 * 10 m = 30 m/s at t = 0, beyond a T/W = 2 vehicle: the loop saturates (errata T1). We therefore

* shape the step with velocity- and acceleration-limited generators whose limits sit inside the
  vehicle's thrust and tilt envelope, and feed their (r, r_dot, r_ddot) to the laws (x_7d_dot and
  x_7d_ddot are exactly the terms E15/E19 restore):
    - `StepShaper`   one axis (z): |r_dot| <= v_max, |r_ddot| <= a_max;
    - `PlanarShaper` x and y together: |(r_dot_x, r_dot_y)| <= v_max, |(r_ddot_x, r_ddot_y)| <= a_lim(t),
      so a diagonal move is a straight line (X and Y identical, as the symmetric model demands) and the
      horizontal acceleration *vector* -- i.e. the tilt -- is what is limited, not each axis separately;
      the controller lowers a_lim(t) while the vertical reference brakes (less thrust -> less tilt room);
* pass the position loop's (phi_d, theta_d, psi_d) through a critically damped second-order command filter
  (`CommandFilter`, command-filtered backstepping, Farrell et al. 2009): x_1d_dot, x_1d_ddot for (30)/(35).

Both shapers are "square-root controllers" (as in ArduPilot): the commanded velocity follows the braking
curve v = sqrt(2 a (|e| - l/2)) far from the target and v = k |e| within l = a/k^2 of it (the two meet with
equal value and slope), evaluated at the position predicted one velocity time constant ahead, which
removes the overshoot the velocity lag would otherwise cause (docs/control.md, "Reference"). `shaped=False`
bypasses a shaper (the paper's raw step); floats and arrays (ops). Pre-roll: control/preview.py. A climb's speed
cap that a freeze can hold (StepShaper.climb_cap): offboard/climbhold.py.
"""
from __future__ import annotations

from math import sqrt

from quadlink.control import preview, zgovern
from quadlink.core.ops import SCALAR, wrap_angle

SHAPER_GAIN_1_S = 6.0   # k, slope of the final linear part of the braking curve [1/s] (docs/control.md)
SMOOTHING_WINDOW_S = 0.3  # default moving-average window [s] (Gains.jerk_filter_s): bounds jerk, hence tilt rate


def _window_ticks(smooth_s, dt):
    """Moving-average length in ticks: an int, or an (N,) int array for per-vehicle windows."""
    if isinstance(smooth_s, (int, float)):
        return round(smooth_s / dt)
    import numpy as np                    # arrays only (batch): numpy costs every process ~50 ms to import
    s = np.asarray(smooth_s, dtype=float)
    if np.any(s > 0) and not np.all(s > 0):
        raise ValueError("jerk_filter_s: a batch may not mix 0 (no filter) with windows > 0")
    return np.round(s / dt).astype(int)


def _on(shaped, smooth_s) -> bool:
    if isinstance(smooth_s, (int, float)):
        return bool(shaped) and smooth_s > 0
    import numpy as np
    return bool(shaped) and bool(np.all(np.asarray(smooth_s) > 0))


class MovingAverage:
    """Running mean of (r, v) over the last n ticks, and its derivative (v_newest - v_oldest)/(n dt).

    Averaging a trajectory whose |r_dot| <= v_max, |r_ddot| <= a_max keeps both bounds, never moves past
    the extremes of r (so adds no overshoot), keeps the final value, and bounds the jerk by 2 a_max/T:
    the acceleration of the averaged reference changes over T = n dt instead of in one tick. The price is
    a delay of T/2. Works on floats and arrays (ring buffer of the values as given).

    n may also be an (N,) integer array (per-vehicle windows, batch of vehicles with different
    jerk_filter_s): the ring buffer is then max(n) long and vehicle k reads the value written n_k ticks
    ago -- the same sums, in the same order, as a MovingAverage(n_k) of its own."""

    def __init__(self, n, dt: float):
        self.dt = dt
        if isinstance(n, (int, float)):
            self.n, self.per_vehicle = max(int(n), 1), False
        else:
            import numpy as np
            n = np.maximum(np.asarray(n, dtype=int), 1)
            self.n, self.per_vehicle = n, True
            self.n_buf, self.cols = int(n.max()), np.arange(n.size)
        self.reset(0.0, 0.0)

    def reset(self, r, v):
        n = self.n
        if self.per_vehicle:
            import numpy as np
            shape = (self.n_buf, self.n.size)
            self.buf_r, self.buf_v = np.broadcast_to(r, shape).copy(), np.broadcast_to(v, shape).copy()
            self.inv = 1.0 / n
        else:
            self.buf_r, self.buf_v = [r] * n, [v] * n
        self.sum_r, self.sum_v = r * n, v * n
        self.i = 0

    def step(self, r, v):
        if self.per_vehicle:
            return self._step_per_vehicle(r, v)
        i, n = self.i, self.n
        old_r, old_v = self.buf_r[i], self.buf_v[i]
        self.buf_r[i], self.buf_v[i] = r, v
        self.i = i + 1 if i + 1 < n else 0
        self.sum_r, self.sum_v = self.sum_r + (r - old_r), self.sum_v + (v - old_v)
        inv = 1.0 / n
        return self.sum_r * inv, self.sum_v * inv, (v - old_v) * (inv / self.dt)

    def _step_per_vehicle(self, r, v):
        i, nb = self.i, self.n_buf
        src = (i - self.n) % nb                  # where vehicle k's value of n_k ticks ago is
        old_r, old_v = self.buf_r[src, self.cols], self.buf_v[src, self.cols]
        self.buf_r[i], self.buf_v[i] = r, v
        self.i = i + 1 if i + 1 < nb else 0
        self.sum_r, self.sum_v = self.sum_r + (r - old_r), self.sum_v + (v - old_v)
        inv = self.inv
        return self.sum_r * inv, self.sum_v * inv, (v - old_v) * (inv / self.dt)


class DelayLine:
    """(r, v) of n ticks ago (n rounded to the nearest tick; 0: this tick's). n may be an (N,) array (per-vehicle
    delays in a batch): the ring buffer is then max(n) + 1 long and vehicle k reads the value written n_k ticks ago."""

    def __init__(self, n):
        if isinstance(n, (int, float)):
            n = max(int(round(n)), 0)
            self.n, self.per_vehicle, self.size = n, False, n + 1
        else:
            import numpy as np
            self.n = np.maximum(np.round(np.asarray(n, dtype=float)).astype(int), 0)
            self.per_vehicle, self.size, self.cols = True, int(self.n.max()) + 1, np.arange(self.n.size)
        self.reset(0.0, 0.0)

    def reset(self, r, v):
        if self.per_vehicle:
            import numpy as np
            shape = (self.size, self.n.size)
            self.buf_r, self.buf_v = np.broadcast_to(r, shape).copy(), np.broadcast_to(v, shape).copy()
        else:
            self.buf_r, self.buf_v = [r] * self.size, [v] * self.size
        self.i = 0

    def step(self, r, v):
        i, size = self.i, self.size
        self.buf_r[i], self.buf_v[i] = r, v
        src = (i - self.n) % size
        self.i = i + 1 if i + 1 < size else 0
        if self.per_vehicle:
            return self.buf_r[src, self.cols], self.buf_v[src, self.cols]
        return self.buf_r[src], self.buf_v[src]


class StepShaper:
    """Per-axis reference (r [m], r_dot [m/s], r_ddot [m/s^2]) that moves toward a target with |r_dot| <= v_max,
    |r_ddot| <= a_max, stopping on the bang-bang braking curve (a 'sqrt controller', as in ArduPilot)."""

    def __init__(self, v_max, a_max, dt, ops=SCALAR, shaped: bool = True, smooth_s: float = SMOOTHING_WINDOW_S,
                 a_max_neg=None, gain_1_s=None, a_brake_descent=None, a_brake_climb=None):
        # a_max limits r_ddot > 0 (z: up), a_max_neg r_ddot < 0 (z: down, i.e. braking a climb); default symmetric;
        # gain_1_s: the final linear region's slope k (default SHAPER_GAIN_1_S; 0 or None = the default)
        a_neg = a_max if a_max_neg is None else a_max_neg
        self.v_max, self.a_max, self.a_neg, self.dt, self.ops, self.shaped = v_max, a_max, a_neg, dt, ops, shaped
        n = _window_ticks(smooth_s, dt)
        self.smooth = MovingAverage(n, dt) if _on(shaped, smooth_s) else None
        self.tau = max(2.0 * dt, 0.02)        # velocity-tracking time constant [s]
        # linear-region gain [1/s]: at least where the curve meets v_max/2; k*tau <= 0.25 (a well damped velocity loop)
        k0 = SHAPER_GAIN_1_S
        if gain_1_s is not None:
            k0 = (gain_1_s if gain_1_s > 0 else k0) if isinstance(gain_1_s, (int, float)) else \
                ops.where(gain_1_s > 0, gain_1_s, k0)
        self.k = ops.minimum(ops.maximum(2.0 * ops.maximum(a_max, a_neg) / v_max, k0), 0.25 / self.tau)
        self.a_brake_descent = a_brake_descent  # [m/s^2] the upward deceleration braking a descent (None: a_max)
        # a_brake_climb [m/s^2]: the downward deceleration that brakes a climb (while r_dot > 0, and the braking curve
        # toward a target above); None: a_neg, which then also starts a descent (the one limit as before)
        self.a_brake_climb = a_brake_climb
        # hold_brake_up(): for a controller that changes a_max during a move (the observer laws re-cap it with the
        # thrust estimate every tick). While the reference moves *down*, its upward acceleration (braking the descent)
        # may then reach a_brake_up, the largest braking deceleration of this descent so far -- the one its braking
        # curve may have been planned on -- so the curve stops exactly at the target even when a_max drops mid-brake
        # (without it the reference passed its target: -8.22 m on a -8 m step). Off (None): the clip as before
        self.a_brake_up = None
        self.r = self.v = self.a = 0.0

    govern = zgovern.govern          # the plan's lead over the vehicle, bounded (control/zgovern.py)
    climb_cap = None                 # e [m] -> a climb's largest speed [m/s] e below the target (offboard/climbhold.py)
    preroll = pending = 0            # ticks the plan is advanced at a reset (control/preview.py; 0 = off)
    preroll_out = preview_gate = None   # its outputs; x/y's gate (vertical shaper, g, ops): none on a descent
    preroll_smoothed = False         # set up with the jerk filter on (preview.run skips it while the filter is off)

    def hold_brake_up(self):
        """Switch on the held braking deceleration of a descent (a_brake_up, see __init__)."""
        self.a_brake_up = self._up_brake(self.a_max)

    def _up_brake(self, a_max):
        b = self.a_brake_descent
        return a_max if b is None else self.ops.minimum(a_max, b)

    def brake_up(self):
        """The upward deceleration the reference may brake a descent with now [m/s^2]."""
        b = self._up_brake(self.a_max)
        return b if self.a_brake_up is None else self.ops.maximum(self.a_brake_up, b)

    def reset(self, r, v=0.0):
        if self.a_brake_up is not None:     # nothing held yet: the first tick takes its capped limit (also mid-descent)
            self.a_brake_up = 0.0 * self.a_max
        self.r, self.v, self.a = r, v * (1.0 if self.shaped else 0.0), 0.0 * v
        self.pending = self.preroll
        if self.smooth is not None:
            self.smooth.reset(self.r, self.v)

    def step(self, target):
        """Advance one tick toward target; returns (r, r_dot, r_ddot) valid for this tick."""
        if not self.shaped:
            self.r, self.v, self.a = target + 0.0 * self.r, 0.0 * self.r, 0.0 * self.r
            return self.r, self.v, self.a
        if self.pending:
            preview.run(self, (target,))
        if self.ops is SCALAR:
            return self._step_float(target)
        ops, a_max, a_neg, k, tau = self.ops, self.a_max, self.a_neg, self.k, self.tau
        v = self.v
        e = target - self.r - v * tau                      # look-ahead by the velocity lag
        ae = ops.fabs(e)
        up_b = self._up_brake(a_max)
        bc = self.a_brake_climb
        ab = ops.where(e >= 0.0, a_neg if bc is None else bc, up_b)   # braking acceleration toward this target
        lin = ab / (k * k)
        v_sqrt = ops.sqrt(2.0 * ab * ops.maximum(ae - 0.5 * lin, 0.0))
        v_des = ops.where(ae <= lin, k * ae, v_sqrt)
        if self.climb_cap is not None:                     # (climbhold.py: one vehicle on floats, fly's)
            raise NotImplementedError("StepShaper.climb_cap is for one vehicle on floats (fly), not a batch")
        v_des = ops.sign(e) * ops.minimum(v_des, self.v_max)
        cap = self.a_brake_up
        if cap is not None:
            cap = self.a_brake_up = ops.where(v < 0.0, ops.maximum(cap, up_b), up_b)
            a_max = ops.where(v < 0.0, cap, a_max)
        elif self.a_brake_descent is not None:
            a_max = ops.where(v < 0.0, up_b, a_max)
        if bc is not None:                                 # a climb brakes at bc, a descent starts at a_neg
            a_neg = ops.where(v > 0.0, bc, a_neg)
        a = ops.clip((v_des - v) / tau, -a_neg, a_max)
        dt = self.dt
        r = self.r
        self.r = r + v * dt + 0.5 * a * dt * dt
        self.v = v + a * dt
        self.a = a
        if self.smooth is not None:
            return self.smooth.step(r, v)
        return r, v, a

    def _step_float(self, target):
        """step() for one vehicle on floats: the same operations in the same order (bit-identical results,
        tests/test_control.py), without the ops-namespace calls."""
        a_max, a_neg, k, tau, v = self.a_max, self.a_neg, self.k, self.tau, self.v
        r = self.r
        e = target - r - v * tau
        b = self.a_brake_descent
        up_b = a_max if b is None or b >= a_max else b
        bc = self.a_brake_climb
        ae, ab = (e, a_neg if bc is None else bc) if e >= 0.0 else (-e, up_b)
        lin = ab / (k * k)
        v_des = k * ae if ae <= lin else sqrt(2.0 * ab * (ae - 0.5 * lin))
        v_max = self.v_max
        if v_des > v_max:
            v_des = v_max
        if self.climb_cap is not None and e > 0.0:         # a climb's approach a freeze can hold (one vehicle)
            v_des = min(v_des, self.climb_cap(e))
        v_des = v_des if e > 0.0 else -v_des if e < 0.0 else 0.0
        a = (v_des - v) / tau
        cap = self.a_brake_up
        if cap is not None:
            if v < 0.0:
                a_max = self.a_brake_up = cap if cap >= up_b else up_b
            else:
                self.a_brake_up = up_b
        elif b is not None and v < 0.0:
            a_max = up_b
        if bc is not None and v > 0.0:                     # a climb brakes at bc, a descent starts at a_neg
            a_neg = bc
        a = -a_neg if a < -a_neg else a_max if a > a_max else a
        dt = self.dt
        self.r = r + v * dt + 0.5 * a * dt * dt
        self.v = v + a * dt
        self.a = a
        if self.smooth is not None:
            return self.smooth.step(r, v)
        return r, v, a


class PlanarShaper:
    """Horizontal reference for x and y together: the StepShaper's law applied to the error *vector*, with
    the speed and acceleration limits on the vector norms. Returns (rx, vx, ax, ry, vy, ay)."""

    def __init__(self, v_max, a_max, dt, ops=SCALAR, shaped: bool = True, smooth_s: float = SMOOTHING_WINDOW_S):
        self.v_max, self.a_max, self.dt, self.ops, self.shaped = v_max, a_max, dt, ops, shaped
        n = _window_ticks(smooth_s, dt)
        self.smooth_x = MovingAverage(n, dt) if _on(shaped, smooth_s) else None
        self.smooth_y = MovingAverage(n, dt) if _on(shaped, smooth_s) else None
        self.tau = max(2.0 * dt, 0.02)
        self.k = ops.minimum(ops.maximum(2.0 * a_max / v_max, SHAPER_GAIN_1_S), 0.25 / self.tau)
        self.rx = self.ry = self.vx = self.vy = self.ax = self.ay = 0.0

    preroll = pending = 0            # as StepShaper's (control/preview.py)
    preroll_out = preview_gate = None
    preroll_smoothed = False

    def reset(self, rx, ry, vx=0.0, vy=0.0):
        keep = 1.0 if self.shaped else 0.0
        self.pending = self.preroll
        self.rx, self.ry, self.vx, self.vy = rx, ry, vx * keep, vy * keep
        self.ax = self.ay = 0.0 * vx
        if self.smooth_x is not None:
            self.smooth_x.reset(self.rx, self.vx)
            self.smooth_y.reset(self.ry, self.vy)

    def step(self, tx, ty, a_lim=None, a_brake=None):
        """Advance one tick toward (tx, ty). a_lim [m/s^2] is this tick's acceleration budget and a_brake
        the deceleration the braking curve may count on for the rest of the move (both capped at a_max;
        a_brake defaults to a_lim). a_brake <= the smallest future a_lim keeps the reference from
        overshooting."""
        if not self.shaped:
            z = 0.0 * self.rx
            self.rx, self.ry, self.vx, self.vy, self.ax, self.ay = tx + z, ty + z, z, z, z, z
            return self.rx, z, z, self.ry, z, z
        if a_brake is None:
            a_brake = a_lim
        if self.pending:
            preview.run(self, (tx, ty, a_lim, a_brake))
        if self.ops is SCALAR:
            return self._step_float(tx, ty, a_lim, a_brake)
        ops, a_max, k, tau = self.ops, self.a_max, self.k, self.tau
        rx, ry, vx, vy = self.rx, self.ry, self.vx, self.vy
        ex, ey = tx - rx - vx * tau, ty - ry - vy * tau      # look-ahead by the velocity lag
        d = ops.sqrt(ex * ex + ey * ey)
        ab = a_max if a_brake is None else ops.minimum(a_brake, a_max)
        lin = ab / (k * k)
        v_sqrt = ops.sqrt(2.0 * ab * ops.maximum(d - 0.5 * lin, 0.0))
        speed = ops.minimum(ops.where(d <= lin, k * d, v_sqrt), self.v_max)
        inv_d = speed / ops.maximum(d, 1e-9)
        ax, ay = (ex * inv_d - vx) / tau, (ey * inv_d - vy) / tau
        an = ops.sqrt(ax * ax + ay * ay)
        lim = a_max if a_lim is None else ops.minimum(a_lim, a_max)
        sc = ops.where(an > lim, lim / ops.maximum(an, 1e-12), 1.0)
        return self.advance(rx, ry, vx, vy, ax * sc, ay * sc)

    def advance(self, rx, ry, vx, vy, ax, ay):
        """Integrate one tick from (rx, ry, vx, vy) at the acceleration chosen (ax, ay) [m/s^2] and return the output
        (the smoothing stage's, if any); the last part of step() and _step_float, floats or arrays."""
        dt = self.dt
        hdt2 = 0.5 * dt * dt
        self.rx, self.ry = rx + vx * dt + ax * hdt2, ry + vy * dt + ay * hdt2
        self.vx, self.vy = vx + ax * dt, vy + ay * dt
        self.ax, self.ay = ax, ay
        if self.smooth_x is not None:
            return self.smooth_x.step(rx, vx) + self.smooth_y.step(ry, vy)
        return rx, vx, ax, ry, vy, ay

    def _step_float(self, tx, ty, a_lim, a_brake):
        """step() on floats: same operations, same order, bit-identical, no ops-namespace calls."""
        a_max, k, tau = self.a_max, self.k, self.tau
        rx, ry, vx, vy = self.rx, self.ry, self.vx, self.vy
        ex, ey = tx - rx - vx * tau, ty - ry - vy * tau
        d = sqrt(ex * ex + ey * ey)
        ab = a_max if a_brake is None or a_brake >= a_max else a_brake
        lin = ab / (k * k)
        speed = k * d if d <= lin else sqrt(2.0 * ab * (d - 0.5 * lin))
        if speed > self.v_max:
            speed = self.v_max
        inv_d = speed / (d if d > 1e-9 else 1e-9)
        ax, ay = (ex * inv_d - vx) / tau, (ey * inv_d - vy) / tau
        an = sqrt(ax * ax + ay * ay)
        lim = a_max if a_lim is None or a_lim >= a_max else a_lim
        if an > lim:
            sc = lim / (an if an > 1e-12 else 1e-12)
            ax, ay = ax * sc, ay * sc
        return self.advance(rx, ry, vx, vy, ax, ay)


class CommandFilter:
    """Second-order filter r_ddot = wn^2 (c - r) - 2 zeta wn r_dot, giving (r, r_dot, r_ddot)."""

    def __init__(self, wn, zeta, dt, wrap: bool = False, ops=SCALAR):
        self.wn2, self.c2, self.dt, self.wrap, self.ops = wn * wn, 2.0 * zeta * wn, dt, wrap, ops
        self.r = self.v = 0.0

    def reset(self, r, v=0.0):
        self.r, self.v = r, v

    def step(self, command):
        e = command - self.r
        if self.wrap:   # shortest way round for yaw
            e = wrap_angle(e, self.ops)
        r, v = self.r, self.v
        a = self.wn2 * e - self.c2 * v
        # semi-implicit Euler: stable for wn*dt < 2 (25 rad/s at 250 Hz: 0.1)
        self.v = v + a * self.dt
        self.r = r + self.v * self.dt
        return r, v, a


def two_stage_braking(v, t1, a1, a2, ops=SCALAR):
    """Equivalent constant deceleration of a stop from speed v [m/s] that may brake at a1 for the next t1 seconds
    and at a2 >= a1 afterwards [m/s^2]: a_eq = v^2 / (2 D) with D the stopping distance of that profile,
        D = v^2 / (2 a1)                                        if v <= a1 t1 (stopped before t1)
        D = v t1 - a1 t1^2 / 2 + (v - a1 t1)^2 / (2 a2)         otherwise.
    A braking curve sqrt(2 a_eq d) therefore stops exactly at the target on that profile (the x/y reference while
    the vertical reference brakes a climb: little thrust, so little tilt, until z stops; docs/control.md 11.3)."""
    stop1 = a1 * t1
    d = ops.where(v <= stop1, v * v / (2.0 * a1), v * t1 - 0.5 * a1 * t1 * t1 + (v - stop1) * (v - stop1) / (2.0 * a2))
    return ops.where(v > 1e-6, v * v / (2.0 * ops.maximum(d, 1e-12)), a1)
