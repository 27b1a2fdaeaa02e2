"""The rates output's freeze guard with the planar shaper's braking kept apart from the hold limit (issue 14, SMALL11).

FreezeGovernor.apply (offboard/freeze.py) puts the rates output's x/y hold limit -- the acceleration toward the target
a freeze may hold -- into the planar shaper's a_max, which is also the deceleration its braking curve counts on: on
the G9S climb NED (0.34, -0.60, -9.24) @ -60 the limit is 0.41 m/s^2 by 0.6 s and the reference crept in on a
0.41 m/s^2 braking curve (docs/flying-real-vehicles.md 11, LONG14). It did so because braking at once at the budget
asks for a pitch-back rate that heldrates._braking_rate_bound cuts (-0.77 rad/s asked, -0.30 allowed), and the vehicle
then overshoots. `OnsetGovernor` keeps a_max nominal and gives the shaper the limit as `a_hold` (the acceleration
toward the target only, never the braking) and a braking onset ramped at `brake_jerk` (control/jerkbrake.py), whose
pitch-back rate brake_jerk / g stays within that bound. A recovery after a freeze brakes as before (both off).
"""
from __future__ import annotations

from quadlink.offboard.freeze import FreezeGovernor


class OnsetGovernor(FreezeGovernor):
    """FreezeGovernor for the rates output with the shaper's hold limit and braking onset apart (module docstring)."""

    def __init__(self, ctl, *, brake_jerk_m_s3: float, **kw):
        if not brake_jerk_m_s3 > 0.0:
            raise ValueError(f"brake_jerk_m_s3 must be > 0, got {brake_jerk_m_s3!r}")
        super().__init__(ctl, **kw)
        self.brake_jerk = brake_jerk_m_s3

    def apply(self, ctl) -> None:
        recovering = self.recovering                    # this tick's limits are the recovery's (it may end in it)
        super().apply(ctl)
        sxy = ctl.shape_xy
        sxy.a_hold = None
        if recovering:
            sxy.brake_jerk = None
            return
        sxy.brake_jerk = self.brake_jerk
        # outside a recovery FreezeGovernor.apply lowers the rates output's a_max below the nominal only to the hold
        # limit (every other branch sets it to the nominal): that limit caps the acceleration toward the target instead
        if sxy.a_max < self.xy0:
            sxy.a_hold, sxy.a_max = sxy.a_max, self.xy0
