"""The horizontal stop the freeze guard counts on (offboard/freeze.py): little tilt room until the vertical
reference is at rest, the hover room afterwards.

While z still moves, the x/y reference's braking curve counts on the worst-case tilt room (controller.py
`budget_worst`: braking a climb leaves little thrust to tilt with), and the freeze guard counted on that same
room for the *whole* of a stop after a freeze. But the vertical reference brakes for a bounded time: once it is
at rest the vertical force is the weight again and the tilt room is the hover one (twice as much with fly's
default gains: 2.08 against 4.81 m/s^2). On a long climb or descent with a horizontal move (NED (2, 5, -8)) z
moves for nearly the whole step, so the guard capped the x/y speed as if the whole stop had the worst room, and
x/y settled 1.64-1.75 x offline where the steps with a short z settle 1.4-1.5 x (docs/history/flying-real-vehicles-sessions.md 11.7).

`Braking(a1, t1, a2)` is that two-stage stop: deceleration a1 for the first t1 seconds of braking, a2 >= a1
afterwards (reference.two_stage_braking's profile). A constant b is Braking(b, 0, b). `z_rest_after_s` is t1's
clock: when the vertical reference is at rest at the latest if quadlink froze now (the hold at the z guard's
acceleration limit, then the reference's braking, plus the delays between the raw shaper and the vehicle).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Braking:
    """A stop at a1 [m/s^2] for the first t1 [s] of braking and a2 [m/s^2] afterwards (a2 >= a1 > 0)."""
    a1: float
    t1: float = 0.0
    a2: float | None = None

    def __post_init__(self):
        a2 = self.a1 if self.a2 is None else self.a2
        if not (self.a1 > 0 and math.isfinite(self.a1) and a2 >= self.a1 and math.isfinite(a2)):
            raise ValueError(f"braking needs 0 < a1 <= a2 (finite), got a1={self.a1!r}, a2={self.a2!r}")
        if not (self.t1 >= 0 and math.isfinite(self.t1)):
            raise ValueError(f"t1 must be a finite number >= 0, got {self.t1!r}")
        object.__setattr__(self, "a2", float(a2))

    @property
    def switch_m_s(self) -> float:
        """The speed at which a stop is still in its first stage when it ends (a1 t1)."""
        return self.a1 * self.t1

    def distance(self, v: float) -> float:
        """Stopping distance [m] from speed v >= 0 [m/s] (v <= 0: 0)."""
        if v <= 0.0:
            return 0.0
        a1, t1, a2 = self.a1, self.t1, self.a2
        s = a1 * t1
        if v <= s:
            return v * v / (2.0 * a1)
        return v * t1 - 0.5 * a1 * t1 * t1 + (v - s) * (v - s) / (2.0 * a2)

    def scaled(self, factor: float, cap: float) -> "Braking":
        """Both decelerations times factor, each at most cap (a recovery's boosted braking)."""
        a1 = min(self.a1 * factor, cap)
        return Braking(a1, self.t1, max(min(self.a2 * factor, cap), a1))

    def largest_speed(self, c0: float, c1: float, room: float) -> float:
        """Largest u with c0 + c1 u + D(u) <= room, D the stopping distance (c1 >= 0); -inf if none. D is
        continued below 0 by u^2 / (2 a1) (the constant-deceleration closed form it generalizes), so that with
        t1 = 0 and a1 = a2 this is exactly the constant-b root."""
        a1, t1, a2 = self.a1, self.t1, self.a2
        s = a1 * t1
        if s > 0.0 and c0 + c1 * s + self.distance(s) <= room:
            # second stage: u t1 - a1 t1^2/2 + (u - s)^2/(2 a2) + c1 u + c0 - room = 0
            A, B, C = 0.5 / a2, c1 + t1 - s / a2, c0 - room + s * s / (2.0 * a2) - 0.5 * a1 * t1 * t1
        elif s > 0.0:
            A, B, C = 0.5 / a1, c1, c0 - room                 # first stage (u < s)
        else:                                                 # t1 = 0: a2 for u > 0, a1 below
            A, B, C = 0.5 / a2, c1, c0 - room
            if c0 > room:
                A = 0.5 / a1
        disc = B * B - 4.0 * A * C
        if disc < 0.0:
            return -math.inf
        return (-B + math.sqrt(disc)) / (2.0 * A)


def as_braking(b) -> Braking:
    """A Braking, or a constant deceleration [m/s^2] as one."""
    return b if isinstance(b, Braking) else Braking(float(b))


def stop_time_s(d_m: float, v_m_s: float, a_m_s2: float) -> float:
    """Time [s] for a reference d_m ahead at speed v_m_s toward it to be at rest there, braking at a_m_s2: the
    braking time plus the rest of the distance at max(v, 0.5 m/s) (controller.stop_time's pace); moving away
    adds the way back."""
    ad, av = abs(d_m), abs(v_m_s)
    rest = ad + av * av / a_m_s2 if d_m * v_m_s < 0.0 else max(ad - av * av / (2.0 * a_m_s2), 0.0)
    return av / a_m_s2 + rest / max(av, 0.5)


def z_rest_after_s(d_m: float, v_m_s: float, a_hold_m_s2: float, hold_s: float, brake_m_s2: float,
                   delay_s: float) -> float:
    """When [s from now] the vertical reference is at rest at the latest if quadlink froze now: the vehicle holds
    the acceleration a_hold toward the target (the z guard's limit, >= 0 counted) for hold_s, then the restarted
    reference brakes at brake_m_s2 from there; delay_s is how far the flown reference lags the raw shaper (the
    smoothing's half window, the inner-loop z delay). d_m, v_m_s: distance to the target and speed toward it."""
    a = max(a_hold_m_s2, 0.0)
    v1 = v_m_s + a * hold_s
    d1 = d_m - (v_m_s * hold_s + 0.5 * a * hold_s * hold_s)
    return hold_s + stop_time_s(d1, v1, brake_m_s2) + delay_s


def accel_limit(d_m: float, v_m_s: float, hold_s: float, lag_s: float, brake_m_s2, margin_m: float):
    """Largest acceleration toward the target that can be held for hold_s (module docstring), m/s^2. brake_m_s2:
    a constant deceleration or a braking.Braking (two stages)."""
    # with u = v + a T:  D(u) + u (T/2 + L) + v T/2 - (d + margin) <= 0   (D(u) = u^2/(2b) for a constant b)
    u = as_braking(brake_m_s2).largest_speed(0.5 * v_m_s * hold_s, 0.5 * hold_s + lag_s, d_m + margin_m)
    return (u - v_m_s) / hold_s


def held_rate_stop_m(v_m_s: float, a0_m_s2: float, jerk_m_s3: float, hold_s: float, lag_s: float,
                     brake_m_s2) -> float:
    """Distance [m] a held tilt rate carries the vehicle toward the target before it stops: for hold_s the
    acceleration ramps from a0 by jerk (g x the rate), then over the reaction lag_s the tilt turns to braking (the
    acceleration ramps linearly from the end-of-hold value a1 to -brake: a tilt reached in the freeze still
    accelerates while the autopilot turns it back), then it brakes at brake (a constant or a braking.Braking: the
    turn-back ramps to its first stage)."""
    brk = as_braking(brake_m_s2)
    T, L, b = hold_s, lag_s, brk.a1
    x1 = v_m_s * T + 0.5 * a0_m_s2 * T * T + jerk_m_s3 * T ** 3 / 6.0
    v1 = v_m_s + a0_m_s2 * T + 0.5 * jerk_m_s3 * T * T
    a1 = a0_m_s2 + jerk_m_s3 * T
    x2 = v1 * L + L * L * (a1 / 3.0 - b / 6.0)
    v2 = v1 + 0.5 * (a1 - b) * L
    return x1 + x2 + brk.distance(v2)


def held_rate_side_max(v_m_s: float, a0_m_s2: float, w_rad_s: float, hold_s: float, lag_s: float, brake_m_s2,
                       margin_m: float, g_m_s2: float = 9.81) -> float:
    """The largest tilt rate in [0, w] [rad/s] that, held for hold_s, carries the vehicle at most margin_m along its
    direction (held_rate_stop_m: the ramp through the hold, the turn-back over lag_s, braking), from the speed v and
    acceleration a0 it has that way now (across the path: offboard/freeze.py _side_rate_bound); 0 if even no rate
    does. The ramp's jerk is the secant's, g (tan(tilt0 + w T) - tan(tilt0)) / T, so the hold ends at exactly the tilt
    it reaches (the linearization at the measured tilt under-counted a held 0.74 rad/s by 24 %); the angle is capped
    short of 90 deg."""
    T = hold_s
    tan0 = a0_m_s2 / g_m_s2
    tilt0 = math.atan(tan0)

    def way(wr):
        j = g_m_s2 * (math.tan(min(tilt0 + wr * T, 1.45)) - tan0) / T
        return held_rate_stop_m(v_m_s, a0_m_s2, j, T, lag_s, brake_m_s2)
    if way(w_rad_s) <= margin_m:
        return w_rad_s
    if way(0.0) > margin_m:
        return 0.0
    return bisect_limit(lambda wr: way(wr) <= margin_m, 0.0, w_rad_s)    # way() grows with the rate


def bisect_limit(ok, good: float, bad: float, steps: int = 24) -> float:
    """The limit between `good` (ok) and `bad` (not ok) of a predicate that flips once between them, by `steps`
    halvings; returns the last value found ok (on good's side). The held-rate bounds' common search."""
    for _ in range(steps):
        mid = 0.5 * (good + bad)
        if ok(mid):
            good = mid
        else:
            bad = mid
    return good


def speed_limit(d_m: float, hold_s: float, lag_s: float, brake_m_s2, margin_m: float) -> float:
    """Largest speed toward the target that may be held (a = 0) for hold_s: v (T + L) + D(v) <= d + margin
    (D(v) = v^2/(2b) for a constant b; brake_m_s2 may be a braking.Braking)."""
    return as_braking(brake_m_s2).largest_speed(0.0, hold_s + lag_s, max(d_m, 0.0) + margin_m)


def held_rate_back_m(v_m_s: float, a0_m_s2: float, jerk_m_s3: float, hold_s: float, lag_s: float,
                     brake_m_s2, back_scale: float = 1.0) -> float:
    """Distance [m] a held *braking* tilt rate (jerk < 0: the thrust turned away from the target) carries the vehicle
    back from the farthest point it reaches toward the target: for hold_s the acceleration ramps from a0 by jerk,
    then over the reaction lag_s the tilt turns back to level (the acceleration ramps linearly from its end-of-hold
    value to 0), then a backward speed left is braked at brake (a constant or a braking.Braking: its first stage).
    0 when the vehicle never turns round. The counterpart of held_rate_stop_m on the far side: a braking rate held
    from a hard braking onset tilts the vehicle far back (ArduPilot's rates 10 m step: 50 deg, 1.46 m behind the
    path after a 0.6 s freeze; docs/history/flying-real-vehicles-sessions.md 11.7). back_scale: the turn-back starts
    at back_scale x the end-of-hold acceleration (the vertical force after the resume over the one held: a hold at a
    climb's braking thrust, heldrates._braking_rate_bound with fly --freeze-speed-bound)."""
    b = as_braking(brake_m_s2).a1
    T, L, v, a0, j = hold_s, lag_s, v_m_s, a0_m_s2, jerk_m_s3

    def x1(t):                                           # the hold
        return v * t + 0.5 * a0 * t * t + j * t ** 3 / 6.0
    v1 = v + a0 * T + 0.5 * j * T * T
    a1 = (a0 + j * T) * back_scale
    xh = x1(T)
    v2 = v1 + 0.5 * a1 * L                               # the turn-back: a(s) = a1 (1 - s / L)
    x2 = xh + v1 * L + a1 * L * L / 3.0
    if v2 >= 0.0:
        return 0.0
    x_end = x2 - v2 * v2 / (2.0 * b)
    # the farthest point toward the target: where the speed first reaches 0 (in the hold or in the turn-back)
    if v <= 0.0:
        x_far = 0.0
    elif v1 <= 0.0:
        # v + a0 t + j t^2 / 2 = 0 on (0, T]: the first root
        t = _first_root(0.5 * j, a0, v, T)
        x_far = x1(t)
    else:
        # v1 + a1 (s - s^2 / (2 L)) = 0 on (0, L]
        s = _first_root(-0.5 * a1 / L, a1, v1, L)
        x_far = xh + v1 * s + a1 * (0.5 * s * s - s ** 3 / (6.0 * L))
    return max(x_far - x_end, 0.0)


def _first_root(a: float, b: float, c: float, t_max: float) -> float:
    """The smallest root in [0, t_max] of a t^2 + b t + c (c > 0, the value at t_max <= 0); t_max if none."""
    if abs(a) < 1e-12:
        return min(max(-c / b, 0.0), t_max) if b != 0.0 else t_max
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return t_max
    r = math.sqrt(disc)
    roots = sorted(t for t in ((-b - r) / (2.0 * a), (-b + r) / (2.0 * a)) if 0.0 <= t <= t_max + 1e-12)
    return roots[0] if roots else t_max
