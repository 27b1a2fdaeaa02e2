"""A climb's approach that a freeze can hold: the vertical plan's speed cap near the top of a climb (issue 14).

The freeze guard (offboard/freeze.py) bounds the raw vertical reference's *acceleration* toward the target so
that holding it for T and braking at the plan's deceleration stops within the margin; near the top that limit
is a held *braking*. Two things are not held:

* the plan's braking itself, held, reverses the climb and the vehicle falls below the target (bundled vehicle,
  attitude output, (10, -10, -10): offboard/heldbrake.py's model gives 0.88 m below from 1.8 m/s 0.4 m short with
  the plan's 5.6 m/s^2). The **tail**: the plan brakes at each speed v with the largest deceleration a(v) that
  may be held there -- heldbrake.held_climb_brake_max at the plan's own distance D(v) short of the target, with
  D(v) = int_0^v w / a(w) dw its stopping distance. The fall grows with a and with D, so the largest a at every
  lower speed (the smallest D) allows the largest a at v: integrated upward from v = 0 this is the fastest
  braking whose held fall stays within the margin at every point (a(0) solves the fall from rest,
  a T^2 / 2 + a T L + (a T)^2 / (2 b_up) = m; a(v) ~ a(0) + v / T while the plan's b is not reached).
  It starts with the shaper's final line v = k e (deceleration k v) as far as that may be held (a tail that met
  the line from above would cross it where the line brakes harder than may be held).
* on the rates output the guard's z clamp floors the held acceleration at 0, not at a braking (freeze.py
  _z_limit), and on RotorPy the thrust sent there only *holds* the climb against its drag (hummingbird, PX4,
  (3, -2, -4) @ -135, 0.6 s at 0.5: 2.78 m/s at 1.49 m short carried to 0.22 m past, 0.97 m past at the peak;
  docs/flying-real-vehicles.md "What fails"). The **coast bound** (coast=True): a climb whose held command keeps
  its speed v for T, the reaction lag L, then brakes at b stops within the margin m iff
  v (T + L) + v^2 / (2 b) <= d + m (braking.speed_limit), b the plan's climb braking (the recovery brakes at
  least that). Along it the deceleration is v / (T + L + v / b) < v / T: a held braking there ends still
  climbing (nothing falls).

`ClimbHoldProfile.speed(e)` is the cap tail(e) [or min(tail(e), coast(e))] at the look-ahead e > 0 [m] below the
target; StepShaper.climb_cap applies it to climbs only (descents and x/y untouched). With it the climb brake cap
(heldbrake.climb_brake_cut, which never cuts below the plan's own braking) counts the tail's a(v) as the plan's, not
the plan's constant b. fly --[no-]freeze-climb-profile (on by default for both outputs since session 19, never through RotorPy's
inversion: docs/history/flying-real-vehicles-sessions.md §11.33, "Session 18: a climb's approach a freeze can hold").
"""
from __future__ import annotations

import math
from bisect import bisect_left

from quadlink.offboard.braking import speed_limit
from quadlink.offboard.heldbrake import climb_brake_fall_m, held_climb_brake_max

DV_M_S = 0.01               # the tail's integration step in speed [m/s]
CHECK_POINTS = 400          # points of the profile where the held fall is checked (worst_fall_m)
FALL_TOL_M = 2e-3           # the check's tolerance on the fall (the tail's table is linear between its points)



def _lerp(xs, ys, x: float) -> float:
    """ys at x, linear between the points of the increasing table xs (x clipped to its range). Pure Python: called
    every tick on tables of a few dozen points, where numpy.interp's conversions cost more than the search."""
    x = min(max(x, xs[0]), xs[-1])
    i = min(max(bisect_left(xs, x), 1), len(xs) - 1)
    x0, x1 = xs[i - 1], xs[i]
    return ys[i - 1] + (ys[i] - ys[i - 1]) * (x - x0) / (x1 - x0)

class ClimbHoldProfile:
    """The climb speed cap [m/s] at a distance e [m] below the target (module docstring). hold_s: the hold plus the
    resume's detection (FreezeGovernor.T); lag_s: the reaction after the resume (RESUME_LAG_Z_S); margin_m: the
    freeze margin; brake_m_s2: the plan's climb braking (the tail's ceiling, the coast bound's b); brake_up_m_s2:
    the recovery's upward braking that stops a fall (FreezeGovernor.z_phys[0]); v_max_m_s: the plan's speed limit;
    k_1_s: the shaper's final slope; coast: the coast bound too."""

    def __init__(self, hold_s: float, lag_s: float, margin_m: float, brake_m_s2: float, brake_up_m_s2: float,
                 v_max_m_s: float, k_1_s: float, coast: bool = False):
        for name, val in (("hold_s", hold_s), ("margin_m", margin_m), ("brake_m_s2", brake_m_s2),
                          ("brake_up_m_s2", brake_up_m_s2), ("v_max_m_s", v_max_m_s), ("k_1_s", k_1_s)):
            if not (val > 0.0 and math.isfinite(val)):
                raise ValueError(f"{name} must be a finite number > 0, got {val!r}")
        if not (lag_s >= 0.0 and math.isfinite(lag_s)):
            raise ValueError(f"lag_s must be a finite number >= 0, got {lag_s!r}")
        self.T, self.L, self.m, self.b, self.b_up = hold_s, lag_s, margin_m, brake_m_s2, brake_up_m_s2
        self.v_max, self.coast = v_max_m_s, coast
        self.k = k_1_s
        self._tail()

    def _tail(self) -> None:
        """The table (v, D(v), a(v)) from v = 0 to v_max: the shaper's line v = k e (D = v / k, a = k v) while k v
        may be held there, then a(v) = held_climb_brake_max(D(v), v, ...) with D integrated (dD = v dv / a)."""
        T, L, b, b_up, m, k = self.T, self.L, self.b, self.b_up, self.m, self.k

        def most(d, v):
            return held_climb_brake_max(d, v, T, L, b_up, m, b)      # at most b (a_hi)
        vs, ds, acc = [0.0], [0.0], [0.0]
        v = 0.0
        while v < self.v_max:                            # the line, while its braking may be held
            v1 = min(v + DV_M_S, self.v_max)
            if k * v1 > most(v1 / k, v1):
                break
            v = v1
            vs.append(v)
            ds.append(v / k)
            acc.append(k * v)
        self.v_line = v
        d = ds[-1]
        while v < self.v_max:                            # the tail
            v1 = min(v + DV_M_S, self.v_max)
            # the segment brakes at what may be held at its end (v1, and D there: predicted, then corrected): the
            # table's line between the points brakes at v a / v1 <= a inside it
            # table's line between the points brakes at v a / v1 <= a inside it. Just inside the bound: where the
            # fall that may be held is the stop short of the target the bound is a <= v1 / T (the hold ends at rest,
            # heldbrake's fall jumps there from 0 to the gap), which rounding must not cross
            a = most(d + v1 * (v1 - v) / most(d, v1), v1) * (1.0 - 1e-6)
            d += v1 * (v1 - v) / a
            v = v1
            vs.append(v)
            ds.append(d)
            acc.append(a)
        self._v, self._d, self._a = vs, ds, acc
        self.a0 = most(0.0, 0.0)                         # the held fall from rest (module docstring)

    def brake_m_s2(self, v: float) -> float:
        """The tail's deceleration a(v) [m/s^2] at speed v [m/s] (linear between the table's points)."""
        return _lerp(self._v, self._a, v)

    def stop_distance_m(self, v: float) -> float:
        """D(v) [m]: the tail's stopping distance from v [m/s] (linear between the table's points)."""
        return _lerp(self._v, self._d, v)

    def tail_speed(self, e_m: float) -> float:
        """D^-1(e) [m/s]: the tail's speed at e [m] short of the target; v_max beyond the table."""
        d = self._d
        if e_m >= d[-1]:
            return self.v_max
        if e_m <= 0.0:
            return 0.0
        return _lerp(d, self._v, e_m)

    def coast_speed(self, e_m: float) -> float:
        """The coast bound's speed at e [m] short of the target: v (T + L) + v^2 / (2 b) <= e + m."""
        return speed_limit(e_m, self.T, self.L, self.b, self.m)

    def speed(self, e_m: float) -> float:
        """The climb speed cap [m/s] at e > 0 [m] below the target."""
        c = self.tail_speed(e_m)
        if self.coast:
            s = self.coast_speed(e_m)
            return s if s < c else c
        return c

    # ------------------------------------------------------------------ the bound, checked
    def deceleration_m_s2(self, e_m: float, de_m: float = 1e-5) -> float:
        """The profile's deceleration at e [m]: v dv/de of the cap (one-sided difference toward the target: the
        cap is continuous with a kink where two of its curves meet; braking toward the target meets the steeper)."""
        v = self.speed(e_m)
        lo = max(e_m - de_m, 0.0)
        return v * (v - self.speed(lo)) / (e_m - lo) if e_m > lo else 0.0

    def fall_m(self, e_m: float) -> float:
        """How far below the target a climb on the profile at e [m] ends if its deceleration there is held for T,
        then the reaction lag, then the recovery's upward braking (heldbrake.climb_brake_fall_m)."""
        return climb_brake_fall_m(self.deceleration_m_s2(e_m), e_m, self.speed(e_m), self.T, self.L, self.b_up)

    def worst_fall_m(self, points: int = CHECK_POINTS) -> float:
        """The largest fall_m over the profile, from the target to where the tail reaches v_max."""
        top = self._d[-1]
        return max(self.fall_m(top * (i / points) ** 2) for i in range(1, points + 1))


def install(gov, ctl) -> ClimbHoldProfile:
    """Put the profile of FreezeGovernor gov's hold, reaction lag, margin and up envelope on ctl's vertical shaper
    (StepShaper.climb_cap; through a LaggedReference wrapper); the coast bound where the guard's z clamp does not
    brake a held climb (every output but attitude: freeze.py _z_limit). Returns the profile."""
    sz = ctl.shape_z
    bc = getattr(sz, "a_brake_climb", None)
    brake = bc if isinstance(bc, float) else gov.z0[1]
    prof = ClimbHoldProfile(gov.T, gov.lag_z_s, gov.margin_m, brake, gov.z_phys[0], gov.vz0, float(sz.k),
                            coast=ctl.output != "attitude")
    sz.climb_cap = prof.speed
    gov.climb_profile = prof                         # heldbrake.climb_brake_cut: the plan's braking is a(v) now
    return prof
