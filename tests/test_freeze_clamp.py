"""The freeze guard's clamp on the setpoint as sent (quadlink/offboard/freeze.py FreezeGovernor.clamp_command,
attitude output) when its vertical limit *raises* the thrust.

After a resume the vehicle may pass its z target still climbing; the altitude loop then asks for all the downward
acceleration it can (U1 = 0: az < -g), and the position loop tilts the thrust direction at its floored vertical
force (controller.update_position: fz >= 0.1 g) to brake x/y. A downward acceleration toward the target may not be
held for a freeze, so the guard raises the thrust to g - a_z. It used to rebuild the attitude from the horizontal
acceleration of the thrust *asked* -- zero for U1 = 0 -- and sent a level attitude: G12 PX4 attitude
(-3.68, 0.71, -2.10) @ 23, vfreeze 0.6 @ 0.5, flew level at thrust 0.33 for ~0.8 s while the attitude reference
was 0.5 rad back, and x coasted 1.1 m past its target (1.09 m off the path). Now the attitude asked is kept and
only the thrust along it is raised (0.29 m)."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor

AF = load_airframe()
G = 9.81


def _guard(st):
    """The guard of a flight restarted at the measured state st (as after a resume), this tick's limits set."""
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="attitude")
    ctl.start(st, (-3.68, -0.71, 2.10), -0.40)
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0))
    gov.apply(ctl)
    return ctl, gov


def _state(z, vz, x=-2.57, vx=-2.44, y=-0.50, vy=-0.49, psi=-0.48):
    st = [0.0] * 12
    st[4], st[6], st[7], st[8], st[9], st[10], st[11] = psi, z, vz, x, vx, y, vy
    return st


def _accel(phi, theta, u1, psi, m):
    """World-frame specific force (x, y, z) [m/s^2] of a setpoint (phi, theta, U1) flown in heading psi."""
    f = u1 / m
    axb, ayb, fz = f * math.cos(phi) * math.sin(theta), -f * math.sin(phi), f * math.cos(phi) * math.cos(theta)
    c, s = math.cos(psi), math.sin(psi)
    return c * axb - s * ayb, s * axb + c * ayb, fz


def test_a_raised_thrust_keeps_the_braking_attitude_asked():
    st = _state(z=2.25, vz=0.79)                       # 0.15 m above the target, still climbing
    ctl, gov = _guard(st)
    phi, theta = -0.31, 0.39                          # the position loop's braking tilt (heading frame)
    ph_c, th_c, u1 = gov.clamp_command(ctl, st, phi, theta, 0.0)
    s, a_z = gov._z_limit(ctl, st)
    assert s < 0 and 0.0 < a_z < G                    # the case: a descent toward the target is limited
    assert (ph_c, th_c) == pytest.approx((phi, theta))   # before: (0, 0), a level attitude
    ax, ay, fz = _accel(ph_c, th_c, u1, st[4], AF.mass_kg)
    assert fz == pytest.approx(G - a_z)               # the vertical force the limit leaves
    ex, ey = ctl.target[0] - st[8], ctl.target[1] - st[10]
    a_toward = (ax * ex + ay * ey) / math.hypot(ex, ey)
    v_toward = (st[9] * ex + st[11] * ey) / math.hypot(ex, ey)
    assert v_toward > 0.0 and a_toward < -0.5 * fz * math.tan(0.39)   # it brakes the approach, with that force


def test_a_raised_thrust_toward_the_target_is_still_cut_to_what_may_be_held():
    """The kept attitude does not escape the horizontal clamp: tilted toward a target 1 m away at 2.4 m/s, the
    acceleration toward it that is sent is at most the hold limit (0: the speed already cannot be held)."""
    st = _state(z=2.25, vz=0.79, x=-2.68, y=-0.71, vy=0.0)
    ctl, gov = _guard(st)
    ph_c, th_c, u1 = gov.clamp_command(ctl, st, 0.0, -0.39, 0.0)   # pitched toward the target (-x, heading -0.48)
    ax, ay, fz = _accel(ph_c, th_c, u1, st[4], AF.mass_kg)
    ex, ey = ctl.target[0] - st[8], ctl.target[1] - st[10]
    assert (ax * ex + ay * ey) / math.hypot(ex, ey) <= 1e-9
    assert fz == pytest.approx(G - gov._z_limit(ctl, st)[1])


def test_a_thrust_that_is_not_raised_keeps_its_horizontal_acceleration():
    """A held climb cut back (less thrust than asked) keeps the horizontal acceleration asked, as before: the
    braking is never cut."""
    st = _state(z=0.94, vz=1.74, x=-0.75, vx=-1.82, y=-0.14, vy=-0.35)
    ctl, gov = _guard(st)
    phi, theta, u1 = 0.0, 0.3, 1.6 * AF.mass_kg * G
    ax0, ay0, fz0 = _accel(phi, theta, u1, st[4], AF.mass_kg)
    ph_c, th_c, u1_c = gov.clamp_command(ctl, st, phi, theta, u1)
    ax, ay, fz = _accel(ph_c, th_c, u1_c, st[4], AF.mass_kg)
    assert fz < fz0 and (ax, ay) == pytest.approx((ax0, ay0))


def _held_climb_overshoot(d, v, a, T, lag, brake):
    """How far past the target [m] a climb d [m] below it at v [m/s] ends: a held for T, then v kept for the lag,
    then braked at brake (integrated)."""
    z, dt, t = 0.0, 1e-4, 0.0
    while v > 0.0:
        acc = a if t < T else (0.0 if t < T + lag else -brake)
        z += v * dt + 0.5 * acc * dt * dt
        v += acc * dt
        t += dt
    return z - d


def test_a_climb_too_fast_to_be_held_is_sent_braking():
    """0.4 m below the target climbing at 2.4 m/s: holding even hover for the freeze ends 1.3 m past it. The
    vertical limit goes negative (down to -brake) and the thrust sent is cut below hover, to what a freeze then
    holds and still stops within the margin. Before, the limit stopped at 0: hover was held (GEN14's G12 PX4
    attitude (-2.92, -0.59, -3.58) @ -29, vfreeze 0.6 @ 0.5: 1.24 m off the path, 0.62 with the clamp)."""
    st = _state(z=1.70, vz=2.4, x=-3.0, vx=0.0, y=-0.71, vy=0.0)
    ctl, gov = _guard(st)
    s, a_z = gov._z_limit(ctl, st)
    brake = gov.z0[1]
    assert s > 0 and -brake <= a_z < 0.0
    assert _held_climb_overshoot(0.40, 2.4, 0.0, gov.T, 0.1, brake) > 1.0          # hover held: far past
    if a_z > -brake:                                   # the largest hold that still stops within the margin
        assert _held_climb_overshoot(0.40, 2.4, a_z, gov.T, 0.1, brake) == pytest.approx(gov.margin_m, abs=0.01)
    ph_c, th_c, u1 = gov.clamp_command(ctl, st, 0.0, 0.0, AF.mass_kg * G)     # hover asked
    assert _accel(ph_c, th_c, u1, st[4], AF.mass_kg)[2] == pytest.approx(G + a_z)


def test_a_descent_toward_the_target_is_never_sent_a_negative_limit():
    """A descent's braking is more thrust (which leaves the tilt room): its limit toward the target stays >= 0."""
    st = _state(z=2.50, vz=-2.4, x=-3.0, vx=0.0, y=-0.71, vy=0.0)
    ctl, gov = _guard(st)
    s, a_z = gov._z_limit(ctl, st)
    assert s < 0 and a_z == 0.0
