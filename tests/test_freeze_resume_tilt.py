"""After a resume, while the recovery brakes a climb at about no thrust, the tilt back is not held back for a second
freeze (offboard/heldrates.py resume_braking / resume_tilt, issue 14).

ArduPilot rates (-0.77, 4.27, -12.39) @ 17, 0.6 s frozen at 0.36 of the step: the hold takes the climb to 9.3 m/s, the
recovery's z braking sends U1 = 0 for ~1 s, and the tilt back toward 35 deg was clipped to (tilt_safe - tilt) / T
and its braking rate judged at g: x/y coasted at ~2.5 m/s 1.6 m past the target, 1.71 m off the path (8d232ee)."""
from __future__ import annotations

import math

import pytest

import testkit.flightmatrix as fm
from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor


def _gov(resumed: bool, az_sent_g: float):
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="rates")
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.295, tilt_max_rad=math.radians(35.0))
    st = [0.0] * 12
    st[6], st[7] = 6.0, 9.0                      # 6 m up, climbing 9 m/s toward 12 m
    ctl.start(st, (0.0, 4.0, 12.0), 0.0)
    if resumed:
        gov.recover(ctl, st)
    gov._az_sent = az_sent_g * ctl.c.gravity_m_s2
    gov.apply(ctl)
    return ctl, gov


def test_without_a_resume_a_held_rate_is_clipped_and_the_tilt_limit_is_the_built_one():
    ctl, gov = _gov(False, -1.0)
    tan0 = gov._tan0
    assert ctl.tan_tilt == tan0 == math.tan(math.radians(35.0))
    # closed form: p held for T = hold_s keeps |phi| <= tilt_safe
    p, _ = gov.rate_bound(-2.0, 0.0, -0.3, 0.0)
    assert p == pytest.approx((-gov.tilt_safe + 0.3) / gov.hold_s)


def test_after_a_resume_braking_at_no_thrust_the_tilt_back_is_free_and_reaches_tilt_safe():
    ctl, gov = _gov(True, -1.0)
    assert gov.resume_braking(0.5)
    assert gov.rate_bound(-2.0, 0.0, -0.3, 0.0) == (-2.0, 0.0)
    assert ctl.tan_tilt == pytest.approx(math.tan(gov.tilt_safe))


def test_after_a_resume_at_hover_thrust_or_on_a_new_leg_nothing_changes():
    ctl, gov = _gov(True, 0.0)                   # the setpoint sends hover force: not a climb braked at no thrust
    assert not gov.resume_braking(0.5)
    assert ctl.tan_tilt is gov._tan0             # the very float: a flight without this case is bit for bit the same
    p, _ = gov.rate_bound(-2.0, 0.0, -0.3, 0.0)
    assert p == pytest.approx((-gov.tilt_safe + 0.3) / gov.hold_s)
    ctl, gov = _gov(True, -1.0)
    ctl.target = (1.0, 1.0, 12.0)                # the next leg
    gov.apply(ctl)
    assert gov.resumed_leg is None and ctl.tan_tilt is gov._tan0 and not gov.resume_braking(0.5)


def test_after_a_resume_the_braking_rate_is_judged_at_the_force_held():
    """The braking rate's way back at the force the setpoint holds (as the --freeze-speed-bound switch counts it), not
    at g: the same bound as a speed-bound governor's, and a less negative cut than the nominal one."""
    st = [0.0] * 12
    st[0], st[6], st[7], st[10], st[11] = 0.1, 6.0, 9.0, 2.5, 2.5      # rolled back a little, 1.5 m short at 2.5 m/s
    ctl, gov = _gov(True, -0.9)
    p_res, _ = gov._toward_rate_bound(3.0, 0.0, st, (0.0, 4.0), 2.0)
    _, nominal = _gov(False, -0.9)
    p_nom, _ = nominal._toward_rate_bound(3.0, 0.0, st, (0.0, 4.0), 2.0)
    ctl2 = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="rates")
    speed = FreezeGovernor(ctl2, hold_s=0.6, margin_m=0.5, lag_xy_s=0.295, tilt_max_rad=math.radians(35.0),
                           speed_bound=True)
    speed._az_sent = -0.9 * ctl2.c.gravity_m_s2
    ctl2.start(st, (0.0, 4.0, 12.0), 0.0)
    p_spd, _ = speed._toward_rate_bound(3.0, 0.0, st, (0.0, 4.0), 2.0)
    assert p_res == p_spd
    assert 0.0 <= p_nom < p_res              # the nominal (at g) cut is the harder one here


@pytest.mark.process
def test_a_freeze_in_a_long_climb_ends_near_the_path(tmp_path):
    """Lockstep, vehicle time (testkit/vfreeze.py): ArduPilot rates, U19's 12.4 m climb, 0.6 s at 0.36. 8d232ee:
    1.71 m off the path it flies undisturbed (x/y 40 % past the target); with the free tilt back 0.83 m."""
    o = fm.judge(fm.run_case(fm.Case("ardupilot", "rates", "-0.77,4.27,-12.39@17", "vfreeze:0.6@0.36",
                                     fly_args=("--no-plots",)), tmp_path / "flight"))
    assert o.path_dev_m is not None and o.path_dev_m < 1.0, f"{o.failures}\n{o.log_tail}"
