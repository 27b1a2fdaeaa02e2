"""The planar shaper's braking with a bounded-jerk onset (issue 14, the rates output's freeze guard).

`PlanarShaper` (control/reference.py) follows the braking curve v = sqrt(2 b (d - l/2)): its acceleration toward the
target jumps from whatever it was to -b within a tick or two, and the reference's moving average (0.3 s) spreads that
over its window -- a pitch-back rate of (a + b) / (0.3 s g), ~0.85 rad/s from a 0.41 m/s^2 approach into a 2.08 m/s^2
braking. On the rates output a pitch-back rate is what a freeze would hold, and heldrates._braking_rate_bound cuts it
(-0.30 rad/s allowed at the G9S climb's onset): the vehicle cannot follow and overshoots. That is why the freeze
guard put its hold limit into the shaper's a_max, which is also the deceleration the braking curve counts on: the
reference then crept in on a 0.41 m/s^2 curve (docs/flying-real-vehicles.md 11, LONG14 / SMALL11).

Here the two are separate (the shaper's fields, None = off, as built):

* `a_hold` [m/s^2]: the largest acceleration *toward* the target this tick (the guard's hold limit); it caps the
  toward-target component only, never the braking;
* `brake_jerk` [m/s^3]: j. Below 0 the toward-target acceleration may fall by at most j per second (the drop of a
  positive acceleration to 0 stays free, as before: a coast is no pitch-back into braking), and the braking curve
  counts on that ramp: from speed s and toward-target acceleration a0 = min(a, 0) the braking profile ramps the
  acceleration to -b at jerk j and then holds -b, and the commanded speed is the largest s whose stop on that profile
  is within the look-ahead distance (braking_speed). Once the ramp is done (a0 = -b) the curve is the shaper's own,
  sqrt(2 b (d - l/2)), and the final linear part v = k d within l = b / k^2 is unchanged.

Closed forms (t1 = (a0 + b) / j the ramp's length, s the speed toward the point):
    ramp:   v(t) = s + a0 t - j t^2 / 2,   x(t) = s t + a0 t^2 / 2 - j t^3 / 6      (0 <= t <= t1)
    stop:   D(s) = x(t1) + v(t1)^2 / (2 b)   if v(t1) >= 0,   else x(t*) with v(t*) = 0 in the ramp;
D grows with s, so the braking speed at distance d is the root of D(s) = d: a quadratic on the outer branch, a
bisection within the ramp. Floats only (the flight's controller; the batch simulation never sets these fields).
"""
from __future__ import annotations

from math import sqrt

# the rates output's braking-onset jerk [m/s^3]: g x 0.3 rad/s, the pitch-back rate heldrates._braking_rate_bound allows
# at the G9S climb's braking onset (NED (0.34, -0.60, -9.24) @ -60, PX4: asked -0.77 rad/s, allowed -0.30; LONG14)
BRAKE_JERK_M_S3 = 3.0


def stop_distance(s: float, a0: float, b: float, j: float) -> float:
    """Distance [m] to rest from speed s >= 0 [m/s] toward a point, acceleration a0 [m/s^2] toward it (<= 0 counts;
    clipped at -b), braking that ramps to -b at jerk j [m/s^3] and then holds b."""
    a0 = max(min(a0, 0.0), -b)
    t1 = (a0 + b) / j
    v1 = s + a0 * t1 - 0.5 * j * t1 * t1
    if v1 >= 0.0:
        return s * t1 + 0.5 * a0 * t1 * t1 - j * t1 ** 3 / 6.0 + v1 * v1 / (2.0 * b)
    # at rest within the ramp: s + a0 t - j t^2 / 2 = 0, the positive root
    t = (a0 + sqrt(a0 * a0 + 2.0 * j * s)) / j
    return s * t + 0.5 * a0 * t * t - j * t ** 3 / 6.0


def braking_speed(d: float, a0: float, b: float, j: float) -> float:
    """The largest speed [m/s] toward a point d [m] ahead whose stop (stop_distance) ends within d: the braking curve
    with a bounded-jerk onset. j -> inf gives sqrt(2 b d)."""
    if d <= 0.0:
        return 0.0
    a0 = max(min(a0, 0.0), -b)
    t1 = (a0 + b) / j
    s_c = max(0.5 * j * t1 * t1 - a0 * t1, 0.0)      # from this speed the rest falls exactly at the ramp's end
    if stop_distance(s_c, a0, b, j) <= d:
        # outer branch: D = s t1 + c1 + (s + c2)^2 / (2 b), with c2 = v(t1) - s and c1 = x(t1) - s t1
        c2 = a0 * t1 - 0.5 * j * t1 * t1
        c1 = 0.5 * a0 * t1 * t1 - j * t1 ** 3 / 6.0
        bb = b * t1 + c2
        return -bb + sqrt(bb * bb - 2.0 * b * (c1 + c2 * c2 / (2.0 * b) - d))
    lo, hi = 0.0, s_c                                # within the ramp: D is increasing on [0, s_c]
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if stop_distance(mid, a0, b, j) <= d:
            lo = mid
        else:
            hi = mid
    return lo


def step(sh, tx: float, ty: float, a_lim, a_brake):
    """PlanarShaper.step with the shaper's a_hold and brake_jerk (either may be None); returns as step() does."""
    a_max, k, tau, dt, j = sh.a_max, sh.k, sh.tau, sh.dt, sh.brake_jerk
    rx, ry, vx, vy = sh.rx, sh.ry, sh.vx, sh.vy
    ex, ey = tx - rx - vx * tau, ty - ry - vy * tau      # look-ahead by the velocity lag, as the shaper's own
    d = sqrt(ex * ex + ey * ey)
    ab = a_max if a_brake is None or a_brake >= a_max else a_brake
    lin = ab / (k * k)
    ux, uy = (ex / d, ey / d) if d > 1e-9 else (0.0, 0.0)
    a_t0 = sh.ax * ux + sh.ay * uy                       # the acceleration toward the point now
    if d <= lin:
        speed = k * d
    elif j is None:
        speed = sqrt(2.0 * ab * (d - 0.5 * lin))
    else:
        speed = braking_speed(d - 0.5 * lin, a_t0, ab, j)
    if speed > sh.v_max:
        speed = sh.v_max
    inv_d = speed / (d if d > 1e-9 else 1e-9)           # the shaper's own operations, in its order (bit-identical off)
    ax, ay = (ex * inv_d - vx) / tau, (ey * inv_d - vy) / tau
    an = sqrt(ax * ax + ay * ay)
    lim = a_max if a_lim is None or a_lim >= a_max else a_lim
    if an > lim:
        sc = lim / (an if an > 1e-12 else 1e-12)
        ax, ay = ax * sc, ay * sc
    a_t = ax * ux + ay * uy
    hi = a_t if sh.a_hold is None else min(a_t, sh.a_hold)
    lo = a_t if j is None or d <= lin else max(a_t, min(a_t0, 0.0) - j * dt)   # the final linear part: unbounded
    if lo > a_t or hi < a_t:                             # only the toward-target component moves
        a_new = lo if lo > a_t else hi
        ax, ay = ax + (a_new - a_t) * ux, ay + (a_new - a_t) * uy
    return sh.advance(rx, ry, vx, vy, ax, ay)
