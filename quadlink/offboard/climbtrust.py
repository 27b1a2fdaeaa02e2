"""The attitude output's climb brake cap under the climb profile: where its floor is the tail's a(v) and where the
plan's constant braking b (issue 14; ATT19, docs/flying-real-vehicles.md "Session 19: the attitude output's climb
profile").

With offboard/climbhold.py's profile the climb brake cap (heldbrake.climb_brake_cut) never cuts below the tail's
braking a(v) at the measured speed, instead of the plan's constant b (5.56 m/s^2 on the bundled vehicle). a(v) is on
the holdable bound with no room above it and is counted in the thrust map's units, so the cap cuts the z loop's
braking wherever the model's braking is not the vehicle's. On the attitude output the cut raises the thrust along the
tilt asked (freeze.py clamp_command), which the position loop set for the low force the z loop asked, and x/y get it:

* a map fitted to a wrong hover point (PX4 (3, -2, -4), --hover-throttle 0.597, true 0.497: the motors' factor 0.976,
  true 0.5; the in-flight scale estimate converges to 1.29 at hover) brakes ~25 % less than it says at braking thrust
  (2 / 3.5 / 5 m/s^2 asked -> 1.44 / 2.58 / 3.79 got). The loop asked ~30 % more than a(v), was cut, saturated
  (U1 = 0 at 1.04 m/s 0.21 m short), and the thrust raised to g - a(v) along its -0.41 rad tilt braked x at 2-3 x its
  plan: 0.39 m behind its reference, x / y 2.01 x offline. With the floor b: 1.18 x.
* near the target a(v) is below what may be held there (~1.6-1.8 m/s^2 at 0-0.3 m/s): with a 30 ms late estimate every
  rising jitter's braking beyond it was cut and x/y circled the target (listed four x both autopilots, nominal: 6 of 8
  unsettled with a(v), 4 with b, the same 4 as without the profile).

So the floor is a(v) only where it was measured to help: while the thrust-scale estimate is at most 1 + MAP_TRUST (a
flight at the reported hover throttle stays at 1.000) and the climb is fast (>= SLOW_M_S[1], b below SLOW_M_S[0],
linear between). There it is what keeps a freeze at the top of a climb with a late estimate on the path: ArduPilot
attitude (10, -10, -10), 30 ms late, 0.6 s at 0.76 (tests/test_held_climb_brake.py): 1.04 m with b, <= 0.49 m with it.
One-sided in the scale: below 1 the map says less braking than the vehicle's (-20 % -> 0.84, 2 -> 2.48 m/s^2), and a
floor raised to b there would let a held braking go further past the bound, not less.
"""
from __future__ import annotations

from quadlink.offboard.climbhold import _lerp

MAP_TRUST = 0.1          # the thrust-scale estimate's excess over 1 up to which the map's braking is trusted
SLOW_M_S = (0.5, 1.0)    # climb speeds [m/s]: below the first the floor is b, above the second a(v), linear between


class MapTrustedBraking:
    """gov.climb_profile for the attitude output: the profile prof (climbhold.ClimbHoldProfile) with brake_m_s2(v) its
    a(v) while tmap's in-flight scale is at most 1 + tol and v >= SLOW_M_S[1], the plan's constant braking prof.b
    when the scale is above or v <= SLOW_M_S[0] (module docstring). tmap None (no map): trusted. Everything else is
    the profile's."""

    def __init__(self, prof, tmap, tol: float = MAP_TRUST):
        if not tol >= 0.0:
            raise ValueError(f"tol must be a number >= 0, got {tol!r}")
        self.prof, self.tmap, self.tol = prof, tmap, tol

    def trusted(self) -> bool:
        tm = self.tmap
        return tm is None or tm.scale <= 1.0 + self.tol

    def brake_m_s2(self, v: float) -> float:
        b = self.prof.b
        if not self.trusted():
            return b
        return _lerp(SLOW_M_S, (b, self.prof.brake_m_s2(v)), v)       # b below SLOW_M_S[0], a(v) above [1]

    def __getattr__(self, name):
        return getattr(self.prof, name)
