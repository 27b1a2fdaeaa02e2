"""The freeze guard judged on the measured state (issue 14, session 15: small steps; `fly --freeze-measured-stop`,
default off).

FreezeGovernor (offboard/freeze.py) keeps the attitude output's x/y hold safe twice: `apply` limits the *raw*
x/y shaper (its hold limit through v_max, at the raw reference's distance and speed), and `clamp_command` cuts
the acceleration the setpoint asks toward the target at the *measured* distance and speed. The raw shaper leads
what the vehicle flies by the smoothing's half window (0.15 s) and the inner-loop lag (0.234 s on PX4 attitude),
so its hold limit is evaluated nearer the target and faster than the vehicle is when that reference is flown,
and it binds below what a freeze of the vehicle could really cost. The x/y stop both count on (xy_braking) has a
first stage of little tilt room until the vertical reference is at rest, timed from the raw vertical reference
as well (z_rest_after_s with the smoothing and inner-loop delays).

A freeze holds the setpoint last sent, from the state the vehicle is in. Its excursion past the target, with d
the measured distance, v the measured speed toward the target, a the held acceleration toward it, T the hold, L
the reaction lag and D the stopping distance of the stop (braking.Braking):

    E = v T + a T^2 / 2 + (v + a T) L + D(v + a T)          (braking.accel_limit solves E <= d + margin for a)

Measured (session 15, PX4 attitude (-0.63, 0, -0.11) @ 51, the x/y guard parts off, 0.6 s vehicle-time freezes at
0.2 / 0.3 / 0.4 / 0.5 / 0.75 x the offline settling): E - d with D at the hover room 4.81 m/s^2 gave +0.29 /
+1.13 / +1.22 / +0.62 / +0.07 m, the flights went +0.11 / +0.98 / +1.23 / +0.68 / +0.10 m past the target; with
the guard's z-timed first stage (2.2-3.0 m/s^2 for 0.5-0.7 s) the form gave +0.40 / +1.65 / +1.50 m on the first
three. So with this switch (attitude output): no hold limit on the raw x/y reference (the command clamp on the
measured state is the x/y guard), and the clamp's stop times its first stage from the *measured* vertical state:
the vertical acceleration last sent held for T from the measured height and climb rate, then the nominal
vertical braking (z_rest_after_s with no reference delay).
"""
from __future__ import annotations

from quadlink.offboard.braking import Braking, z_rest_after_s


def measured_z_stop(z_m: float, vz_m_s: float, z_target_m: float, az_sent_m_s2: float, hold_s: float,
                    brake_up_m_s2: float, brake_down_m_s2: float) -> tuple:
    """(when the vertical motion is at rest at the latest if quadlink froze now [s], (sign toward the z target,
    speed toward it after the hold [m/s])) from the measured height z_m [m] and climb rate vz_m_s [m/s] (paper
    frame, z up): the vehicle holds az_sent_m_s2 (the vertical acceleration of the last setpoint) for hold_s, then
    brakes at the nominal vertical deceleration (brake_down_m_s2 for a climb, brake_up_m_s2 for a descent)."""
    d = z_target_m - z_m
    s = 1.0 if d >= 0.0 else -1.0
    a_hold = s * az_sent_m_s2
    brake = brake_down_m_s2 if s > 0 else brake_up_m_s2
    rest = z_rest_after_s(abs(d), s * vz_m_s, a_hold, hold_s, brake, 0.0)
    return rest, (s, s * vz_m_s + max(a_hold, 0.0) * hold_s)


def measured_xy_braking(gov, ctl, st) -> Braking:
    """FreezeGovernor.xy_braking with its first stage timed from the measured vertical state st (z st[6], vz st[7])
    instead of the raw vertical reference."""
    up0, dn0 = gov.z0
    return gov.xy_braking(ctl, measured_z_stop(st[6], st[7], ctl.target[2], gov._az_sent, gov.T, up0, dn0))
