"""A recovery whose vertical reference restarts too fast to stop before its target (offboard/freeze.py apply, issue 14).

RotorPy rates (10, -10, -10), 0.6 s frozen at 0.5 of the step: at the resume 0.61 m below the target at 4.51 m/s up.
At e731413 the recovery ended as soon as the rolled-forward reference passed the target (moving away counted as
done), and from there the braking of the overshoot was capped by the approach's hold limit (the descent's toward-target
acceleration, down to 0.1 m/s^2): the reference stopped 0.97 m past the target, the flight 1.08 m off its path."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor
from quadlink.offboard.preroll import _stages


def _resume(z, vz, tz=10.0):
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="rates")
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.295, tilt_max_rad=math.radians(35.0))
    st = [0.0] * 12
    st[6], st[7] = z, vz
    ctl.start(st, (0.0, 0.0, tz), 0.0)
    gov.recover(ctl, st)
    return ctl, gov


def test_a_restarted_climb_past_its_target_brakes_at_the_recovery_envelope():
    """The raw reference stops where braking at b = min(boost x the nominal climb braking, 0.9 g) from the restart
    takes it: z0 + v^2 / (2 b) (closed form; e731413: 10.97 m), and the recovery lasts until it has turned back."""
    z0, v0, tz = 9.39, 4.51, 10.0
    ctl, gov = _resume(z0, v0, tz)
    raw = _stages(ctl.shape_z)[0]
    b = min(gov.z0[1] * gov.boost, gov.z_phys[1])
    z_max, turned = -math.inf, False
    for _ in range(500):
        if gov.recovering:
            assert raw.v > -0.05 or turned      # still recovering: it has not come back down yet
        gov.apply(ctl)
        ctl.shape_z.step(tz)
        z_max = max(z_max, raw.r)
        turned |= raw.v <= 0.0
    assert z_max == pytest.approx(z0 + v0 * v0 / (2.0 * b), abs=0.02)
    assert not gov.recovering and abs(raw.r - tz) < 0.05


def test_a_restart_that_can_stop_before_the_target_is_unchanged():
    """1.6 m/s 3 m below: the nominal braking stops before the target, the recovery ends on the first tick and the
    reference never passes the target."""
    ctl, gov = _resume(7.0, 1.6)
    raw = _stages(ctl.shape_z)[0]
    z_max = -math.inf
    for _ in range(750):
        gov.apply(ctl)
        ctl.shape_z.step(10.0)
        z_max = max(z_max, raw.r)
    assert not gov.recovering and z_max <= 10.0 + 1e-6
