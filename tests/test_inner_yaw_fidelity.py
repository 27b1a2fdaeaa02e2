"""The autopilots' yaw limits in sim_vehicle's inner loops, pinned against closed forms of the autopilots' sources.

ArduPilot 4.5 (AC_AttitudeControl::thrust_heading_rotation_angles): the heading error between the attitude target and
the body is limited to min(inv_sqrt_controller(1 / ATC_RAT_YAW_P, ATC_ANG_YAW_P, clip(ATC_ACCEL_Y_MAX / 2,
10, 120 deg/s^2)), 45 deg) -- the error whose rate demand saturates the yaw output at zero yaw rate -- and the target
is moved back to that error. (Before: 120 deg/s^2 / ATC_ANG_YAW_P = 26.7 deg whatever the rate gain.)
PX4 v1.14-1.16 (AttitudeControl::update): the yaw part of the error rotation is scaled by MC_YAW_WEIGHT before the
quaternion error is taken, MC_YAW_P is divided by the weight (setProportionalGain), and the rate setpoint is clipped
to MC_YAWRATE_MAX: a pure heading error a gives r = 2 sin(w a / 2) MC_YAW_P / w, at most MC_YAWRATE_MAX.
"""
import math
import random

import pytest

from inner_helpers import hover_cmd, hovering

from sim_vehicle.inner import quat
from sim_vehicle.inner.ardupilot import (heading_error_max, inv_sqrt_controller, sqrt_controller,
                                         thrust_vector_rotation_angles)
from sim_vehicle.inner.px4 import AttitudeControl

A_YAW = math.radians(120.0)        # clip(ATC_ACCEL_Y_MAX 270 deg/s^2 / 2, 10, 120) = AC_ATTITUDE_ACCEL_Y_CONTROLLER_MAX


def _closed_form(rate_p, ang_p, accel):
    """The sqrt controller's error for the output 1 / rate_p, written out: linear below accel / ang_p, else
    accel / (2 ang_p^2) + out^2 / (2 accel); at most 45 deg."""
    out = 1.0 / rate_p
    e = out / ang_p if out < accel / ang_p else 0.5 * accel / ang_p ** 2 + out * out / (2.0 * accel)
    return min(e, math.radians(45.0))


@pytest.mark.parametrize("rate_p, accel_cdss, expect_deg", [
    (1.5, 27000.0, 9.0422),        # the OS4's ATC_RAT_YAW_P (sim_vehicle AIRFRAME_VALUES): sqrt region
    (0.18, 27000.0, 45.0),         # ArduPilot's shipped ATC_RAT_YAW_P: 7.4 rad, capped at 45 deg
    (3.0, 27000.0, 4.2441),        # 1/3 rad/s is below 120 deg/s^2 / 4.5: the linear region
    (1.5, 1000.0, 45.0),           # ATC_ACCEL_Y_MAX 10 deg/s^2 -> 5 -> clipped to 10 deg/s^2: a long sqrt region
    (1.5, 8000.0, 19.2255),        # 40 deg/s^2 (inside the clip)
])
def test_ardupilot_heading_error_limit_closed_form(rate_p, accel_cdss, expect_deg):
    accel = math.radians(accel_cdss / 100.0)
    lim = heading_error_max(rate_p, 4.5, accel)
    a_ctl = min(max(accel / 2.0, math.radians(10.0)), A_YAW)
    assert lim == pytest.approx(_closed_form(rate_p, 4.5, a_ctl), rel=1e-12)
    assert math.degrees(lim) == pytest.approx(expect_deg, abs=1e-3)
    assert heading_error_max(0.0, 4.5, accel) is None and heading_error_max(rate_p, 0.0, accel) is None


def test_inv_sqrt_controller_inverts_sqrt_controller():
    rng = random.Random(14)
    for _ in range(200):
        p, d = rng.uniform(0.5, 12.0), rng.uniform(0.05, 20.0)
        out = rng.uniform(-20.0, 20.0)
        assert sqrt_controller(inv_sqrt_controller(out, p, d), p, d, 0.0) == pytest.approx(out, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("rate_p", [1.5, 0.18, 3.0])
def test_ardupilot_moves_its_target_to_the_heading_limit(rate_p):
    # a target 60 deg of heading ahead of a level body: after one controller step the target sits exactly at the
    # limit from the body (1.5: 9.04 deg, 0.18: 45 deg), its tilt untouched
    _ph, loop = hovering("ardupilot", atc_rat_yaw_p=rate_p)
    ap = loop.ctl
    body = (1.0, 0.0, 0.0, 0.0)
    ap.att_target = quat.from_rotation_vector((0.0, 0.0, math.radians(60.0)))
    ap._run_quat(body, (0.0, 0.0, 0.0))
    err = thrust_vector_rotation_angles(ap.att_target, body)[0]
    lim = heading_error_max(rate_p, 4.5, math.radians(270.0))
    assert err[2] == pytest.approx(lim, abs=1e-9)
    assert abs(err[0]) < 1e-12 and abs(err[1]) < 1e-12


def test_ardupilot_shipped_yaw_gains_reach_past_the_old_limit():
    # ArduPilot's shipped yaw rate gains (P 0.18, I 0.018, FLTE 2.5 Hz) on the OS4's small yaw authority: the yaw
    # loop lags the shaped target by more than the old 26.7 deg during a 90 deg turn, and never by more than 45
    ph, loop = hovering("ardupilot", atc_rat_yaw_p=0.18, atc_rat_yaw_i=0.018, atc_rat_yaw_flte=2.5)
    ap = loop.ctl
    worst = [0.0]
    step = ap.step

    def spy(q, gyro, target, thrust, landed):
        out = step(q, gyro, target, thrust, landed)
        worst[0] = max(worst[0], abs(thrust_vector_rotation_angles(ap.att_target, q)[0][2]))
        return out
    ap.step = spy
    cmd = hover_cmd(loop, (0.0, 0.0, math.radians(90.0)))
    for k in range(int(2.0 / ph.step_s)):
        if k % 4 == 0:
            ph.set_rotor_command(cmd)
        ph.step()
    assert math.radians(30.0) < worst[0] <= math.radians(45.0) + 1e-9


@pytest.mark.parametrize("angle_deg, weight", [(30.0, 0.4), (120.0, 0.4), (120.0, 1.0), (10.0, 0.7)])
def test_px4_yaw_weight_closed_form(angle_deg, weight):
    kp_yaw = 2.8
    ctl = AttitudeControl((6.5, 6.5, kp_yaw), weight, (100.0, 100.0, 100.0))
    a = math.radians(angle_deg)
    r = ctl.update((1.0, 0.0, 0.0, 0.0), quat.from_rotation_vector((0.0, 0.0, a)))
    assert r[2] == pytest.approx(2.0 * math.sin(weight * a / 2.0) * kp_yaw / weight, rel=1e-9)
    assert abs(r[0]) < 1e-12 and abs(r[1]) < 1e-12


def test_px4_yaw_rate_limit_and_shipped_defaults():
    # MC_YAW_P 2.8, MC_YAW_WEIGHT 0.4, MC_YAWRATE_MAX 200 deg/s (mc_att_control_params.c): a 90 deg heading error
    # asks for 2 sin(18 deg) 7 = 4.33 rad/s, clipped to 200 deg/s; 30 deg asks for 1.46 rad/s, not clipped
    from sim_vehicle.inner import param_rows
    d = {r[0]: float(r[4]) for r in param_rows(None)}
    assert (d["mc_yaw_p"], d["mc_yaw_weight"], d["mc_yawrate_max"]) == (2.8, 0.4, 200.0)
    ctl = AttitudeControl((6.5, 6.5, 2.8), 0.4, tuple(math.radians(v) for v in (220.0, 220.0, 200.0)))
    level = (1.0, 0.0, 0.0, 0.0)
    assert ctl.update(level, quat.from_rotation_vector((0.0, 0.0, math.radians(90.0))))[2] == \
        pytest.approx(math.radians(200.0))
    assert ctl.update(level, quat.from_rotation_vector((0.0, 0.0, math.radians(-30.0))))[2] == \
        pytest.approx(-2.0 * math.sin(math.radians(6.0)) * 7.0, rel=1e-9)


def test_quadlinks_copy_of_the_ardupilot_limit_matches_the_vehicles():
    # quadlink's HeadingTarget (offboard/yaw.py) keeps ArduPilot's heading target within the same limit, from the
    # parameters the vehicle reports (ATC_RAT_YAW_P, ATC_ANG_YAW_P, ATC_ACCEL_Y_MAX; missing: ArduPilot's shipped)
    from quadlink.offboard.yaw import ap_heading_error_max, param_names, target_for
    rng = random.Random(7)
    for _ in range(200):
        rp, ap, acc = rng.uniform(0.05, 3.0), rng.uniform(0.5, 12.0), math.radians(rng.uniform(0.0, 720.0))
        assert ap_heading_error_max(rp, ap, acc) == pytest.approx(heading_error_max(rp, ap, acc), rel=1e-12)
    assert {"ATC_RAT_YAW_P", "ATC_ANG_YAW_P", "ATC_ACCEL_Y_MAX"} <= set(param_names("ardupilot"))
    assert target_for({}).err_max == pytest.approx(math.radians(45.0))
    assert math.degrees(target_for({"ATC_RAT_YAW_P": 1.5}).err_max) == pytest.approx(9.0422, abs=1e-3)
    assert math.degrees(target_for({"ATC_RAT_YAW_P": 1.5, "ATC_ANG_YAW_P": None, "ATC_ACCEL_Y_MAX": math.nan}).err_max) \
        == pytest.approx(9.0422, abs=1e-3)
    assert target_for({"ATC_RAT_YAW_P": 0.0}).err_max == pytest.approx(math.radians(45.0))
