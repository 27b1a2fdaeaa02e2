"""The freeze guard judged on the measured state (quadlink/offboard/measuredstop.py, `fly --freeze-measured-stop`):
the vertical stop a freeze now would produce, from the measured height and climb rate, and the attitude output's
x/y guard with it (no hold limit on the raw x/y reference; the command clamp's stop timed from the measured z)."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.braking import Braking, accel_limit, speed_limit
from quadlink.offboard.freeze import FreezeGovernor
from quadlink.offboard.measuredstop import measured_xy_braking, measured_z_stop

pytestmark = pytest.mark.unit
AF = load_airframe()
KW = dict(hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0))


def test_a_held_climb_is_at_rest_after_the_hold_the_braking_and_the_rest_at_its_pace():
    """z 0 -> 1 m at rest, 2 m/s^2 up held 0.6 s: 1.2 m/s and 0.36 m after the hold; braking at 3 m/s^2 takes
    0.4 s and 0.24 m, the remaining 0.4 m at 1.2 m/s 0.333 s (braking.stop_time_s's pace): 1.333 s in all."""
    rest, (s, v_after) = measured_z_stop(0.0, 0.0, 1.0, 2.0, 0.6, 6.0, 3.0)
    assert rest == pytest.approx(0.6 + 0.4 + 0.4 / 1.2, abs=1e-12)
    assert (s, v_after) == (1.0, pytest.approx(1.2, abs=1e-12))


def test_a_descent_is_the_mirrored_climb():
    """z -> -z (and the up / down braking swapped): the same stop, toward -z."""
    for z, vz, tz, az in ((0.0, 0.0, 1.0, 2.0), (0.3, 0.8, 1.1, -1.0), (2.0, -0.5, 1.4, 0.7)):
        up, down = 6.0, 3.0
        a = measured_z_stop(z, vz, tz, az, 0.6, up, down)
        b = measured_z_stop(-z, -vz, -tz, -az, 0.6, down, up)
        assert b[0] == pytest.approx(a[0], abs=1e-12)
        assert b[1] == (-a[1][0], pytest.approx(a[1][1], abs=1e-12))


def test_an_acceleration_away_from_the_target_is_not_counted_as_a_faster_stop():
    """A held acceleration away from the z target counts as 0 (z_rest_after_s's bound): climbing 0.5 m/s 1 m below
    the target with -3 m/s^2 sent, the vehicle is still counted at 0.5 m/s after the hold, 0.3 m nearer."""
    rest, (s, v_after) = measured_z_stop(0.0, 0.5, 1.0, -3.0, 0.6, 6.0, 3.0)
    assert v_after == pytest.approx(0.5)
    # 0.7 m left at 0.5 m/s: braking 0.5 / 3 s over 0.0417 m, the rest at the 0.5 m/s pace
    assert rest == pytest.approx(0.6 + 0.5 / 3.0 + (0.7 - 0.25 / 6.0) / 0.5, abs=1e-12)


def _lift_off(measured_stop: bool):
    """A small step from hover: 0.63 m in x, 0.11 m up, the references just started (z still to climb), 1.5 m/s^2
    up last sent (a freeze now holds that climb: the raw stop's first stage)."""
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="attitude")
    st = [0.0] * 12
    st[6] = 1.0
    ctl.start(st, (-0.63, 0.0, 1.11), 0.0)
    gov = FreezeGovernor(ctl, measured_stop=measured_stop, **KW)
    gov._az_sent = 1.5
    gov.apply(ctl)
    return ctl, gov, st


def test_the_stop_of_a_vehicle_at_rest_at_its_height_is_the_hover_one():
    """The raw vertical reference still climbs 0.11 m, so its stop has a first stage of little tilt room; a vehicle
    measured at its z target at rest, with no vertical acceleration sent, has none: the hover room from the start."""
    ctl, gov, st = _lift_off(True)
    raw = gov.xy_braking(ctl)
    assert raw.t1 > 0.0 and raw.a1 < raw.a2                   # the case: a first stage from the raw reference
    st = list(st)
    st[6] = 1.11                                              # at the target height, at rest
    gov._az_sent = 0.0
    meas = measured_xy_braking(gov, ctl, st)
    assert (meas.a1, meas.t1, meas.a2) == (pytest.approx(raw.a2), 0.0, pytest.approx(raw.a2))
    assert gov.xy_braking(ctl) == raw                         # apply()'s raw timing is left as it was


@pytest.mark.parametrize("measured_stop", [False, True])
def test_the_clamp_cuts_the_tilt_toward_the_target_to_the_limit_of_its_stop(measured_stop):
    """Tilted 20 deg toward the target 0.63 m away at 0.3 m/s, at the target height at rest: the acceleration sent
    toward the target is the hold limit of the stop the guard counts -- with the switch the measured one (hover
    room at once), without it the raw reference's two stages (a smaller limit)."""
    ctl, gov, st = _lift_off(measured_stop)
    st = list(st)
    st[6], st[9] = 1.11, -0.3
    gov._az_sent = 0.0
    brk = measured_xy_braking(gov, ctl, st) if measured_stop else gov.xy_braking(ctl)
    lim = accel_limit(0.63, 0.3, gov.T, gov.lag_xy_s, brk, gov.margin_m)
    theta = -math.radians(20.0)                               # -x (the target) in heading 0: pitch down
    ph, th, u1 = gov.clamp_command(ctl, st, 0.0, theta, AF.mass_kg * 9.81 / math.cos(theta))
    f = u1 / AF.mass_kg
    a_toward = -f * math.cos(ph) * math.sin(th)
    assert 0.0 < lim < 9.81 * math.tan(math.radians(20.0))    # the case: the tilt is cut
    assert a_toward == pytest.approx(lim, rel=1e-9)
    hover = accel_limit(0.63, 0.3, gov.T, gov.lag_xy_s, Braking(brk.a2), gov.margin_m)
    assert (lim == pytest.approx(hover)) is measured_stop


def test_with_the_switch_the_raw_reference_has_no_hold_limit_on_the_attitude_output():
    """apply()'s attitude branch: off, the raw x/y reference may accelerate only at the hold limit (v_max = v + a
    tau); on, its v_max is the coast cap alone (the clamp on the measured state is the x/y guard)."""
    ctl0, gov0, _ = _lift_off(False)
    ctl1, gov1, _ = _lift_off(True)
    a = accel_limit(0.63, 0.0, gov0.T, gov0.lag_xy_s, gov0.xy_braking(ctl0), gov0.margin_m)
    assert 0.3 < a < gov0.xy0                                 # the case: the hold limit is below the nominal 6 m/s^2
    assert ctl0.shape_xy.v_max == pytest.approx(a * ctl0.shape_xy.tau)
    cap = speed_limit(0.63, gov1.T, gov1.lag_xy_s, gov1.xy_braking(ctl1), gov1.margin_m)
    assert ctl1.shape_xy.v_max == pytest.approx(min(gov1.vxy0, cap)) and cap > 0.9   # ~1.1 m/s at 0.63 m
    assert ctl0.shape_xy.a_max == ctl1.shape_xy.a_max == gov0.xy0
