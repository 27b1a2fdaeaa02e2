"""Unit tests of the shaped heading reference (quadlink/offboard/yaw.py): limits respected, the shortest way round
through +-180 deg, time-optimal within a margin, exact derivatives, and the limits taken from the airframe and
the autopilot's parameters."""
from __future__ import annotations

import math

import pytest

from quadlink.core.ops import wrap_angle
from quadlink.core.params import load_airframe
from quadlink.offboard import yaw

DT = 0.004


def _run(shaper, start, command, t_s):
    shaper.reset(start)
    out = [shaper.step(command) for _ in range(int(round(t_s / DT)))]
    return out


@pytest.mark.parametrize("start_deg,cmd_deg", [(0, 90), (0, -135), (170, -170), (-179, 179), (0, 179),
                                               (90, -90.5), (-30, 200), (45, 45)])
def test_turns_the_shortest_way_within_its_limits_and_arrives(start_deg, cmd_deg):
    rate, acc = math.radians(120), math.radians(108)
    s = yaw.YawShaper(rate, acc, DT)
    start, cmd = math.radians(start_deg), math.radians(cmd_deg)
    out = _run(s, start, cmd, 6.0)
    turn = wrap_angle(cmd - start)
    travelled = out[-1][0] - start
    assert travelled == pytest.approx(turn, abs=math.radians(0.2))        # arrived, the short way
    assert abs(wrap_angle(out[-1][0] - cmd)) < math.radians(0.2)
    for r, v, a in out:
        assert abs(v) <= rate + 1e-9 and abs(a) <= acc + 1e-9
        # never beyond the target (no overshoot of the reference), never the wrong way
        assert -1e-9 <= (r - start) * math.copysign(1.0, turn or 1.0) <= abs(turn) + 1e-6


def test_derivatives_are_exact():
    """r' is the difference quotient of r and r'' that of r' (semi-implicit Euler, as the command filter)."""
    s = yaw.YawShaper(math.radians(120), math.radians(108), DT)
    out = _run(s, 0.0, math.radians(90), 3.0)
    for (r0, v0, a0), (r1, v1, _) in zip(out, out[1:]):
        assert v1 == pytest.approx(v0 + a0 * DT, abs=1e-12)
        assert r1 == pytest.approx(r0 + v1 * DT, abs=1e-12)


def test_close_to_the_time_optimal_turn():
    """Bang-bang with a rate limit: a 90 deg turn at 108 deg/s^2 (peak 98.6 deg/s < 120) takes 2 sqrt(90/108)
    = 1.83 s to the target; within 0.5 deg of it the linear approach of the last degree lands within 5 % of that."""
    acc = math.radians(108)
    s = yaw.YawShaper(math.radians(120), acc, DT)
    out = _run(s, 0.0, math.radians(90), 4.0)
    t_in = next(i for i, o in enumerate(out) if o[0] >= math.radians(89.5)) * DT      # within 0.5 deg
    t_opt = 2.0 * math.sqrt(math.radians(90) / acc)
    assert t_opt * 0.95 < t_in < t_opt * 1.05
    # rate-limited: a 180 deg turn at 60 deg/s cruises at the limit
    s = yaw.YawShaper(math.radians(60), math.radians(300), DT)
    out = _run(s, 0.0, math.radians(179), 5.0)
    assert max(abs(o[1]) for o in out) == pytest.approx(math.radians(60), rel=1e-9)


def test_a_moving_command_is_followed_without_a_jump():
    """A command that itself turns (a path's heading) through +-180: the reference follows continuously."""
    s = yaw.YawShaper(math.radians(120), math.radians(108), DT)
    s.reset(math.radians(170))
    prev = None
    for k in range(1500):
        cmd = wrap_angle(math.radians(170) + math.radians(40) * k * DT)     # 40 deg/s through 180
        r, v, a = s.step(cmd)
        if prev is not None:
            assert abs(r - prev) < math.radians(120) * DT + 1e-9
        prev = r
    assert abs(wrap_angle(r - cmd)) < math.radians(3.0)
    assert v == pytest.approx(math.radians(40), abs=math.radians(1.0))


def test_sqrt_speed_is_continuous_and_stops_on_target():
    acc, k = 2.0, 4.0
    d = acc / k ** 2
    assert yaw.sqrt_speed(d, acc, k) == pytest.approx(k * d)
    assert yaw.sqrt_speed(d * (1 + 1e-9), acc, k) == pytest.approx(k * d, rel=1e-6)
    assert yaw.sqrt_speed(-1.0, acc, k) == -yaw.sqrt_speed(1.0, acc, k)
    # far away: the speed from which a constant deceleration acc stops at the target (minus the linear part)
    assert yaw.sqrt_speed(10.0, acc, k) == pytest.approx(math.sqrt(2 * acc * (10.0 - d / 2)))


def test_limits_from_the_airframe_and_the_autopilot():
    af = load_airframe()
    authority = 4 * af.drag_coeff_N_m_s2 * af.omega_max_rad_s ** 2 / af.izz_kg_m2       # 23.6 rad/s^2 (OS4)
    rate, acc, _ = yaw.limits(af, {})
    assert acc == pytest.approx(yaw.YAW_TORQUE_SHARE * authority)
    assert rate == pytest.approx(yaw.RATE_MAX_RAD_S)
    rate, acc, src = yaw.limits(af, {"MC_YAWRATE_MAX": 45.0})
    assert rate == pytest.approx(math.radians(45.0)) and src["rate"] == "MC_YAWRATE_MAX"
    rate, acc, src = yaw.limits(af, {"ATC_RATE_Y_MAX": 0.0, "ATC_ACCEL_Y_MAX": 5000.0})   # 0 = no rate limit
    assert rate == pytest.approx(yaw.RATE_MAX_RAD_S)
    assert acc == pytest.approx(math.radians(50.0)) and src["accel"] == "ATC_ACCEL_Y_MAX"
    assert yaw.param_names("px4") == ("MC_YAWRATE_MAX",) and yaw.param_names("other") == ()


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_refuses_bad_limits(bad):
    with pytest.raises(ValueError, match="rate_max_rad_s"):
        yaw.YawShaper(bad, 1.0, DT)


class _Filt:
    def __init__(self, r, v):
        self.r, self.v = r, v


class _Ctl:
    def __init__(self, phi, theta, p=0.0, q=0.0):
        self.filt_phi, self.filt_theta = _Filt(phi, p), _Filt(theta, q)


@pytest.mark.parametrize("psi0_deg,psi1_deg", [(0, 30), (179, -179), (-170, 160), (45, 45)])
def test_tilt_filters_follow_the_heading(psi0_deg, psi1_deg):
    """A world-fixed thrust direction stays world-fixed in the filters when the heading turns: their state after
    follow_heading is the tilt the same direction has in the new heading (loop.tilt_for_heading, exact, agrees to
    second order at 3 deg of tilt), turned the short way through +-180."""
    from quadlink.offboard.loop import tilt_for_heading
    phi, theta = math.radians(2.0), math.radians(-2.5)
    ctl = _Ctl(phi, theta, 0.1, -0.2)
    psi0, psi1 = math.radians(psi0_deg), math.radians(psi1_deg)
    yaw.follow_heading(ctl, psi0)                     # first call: remembers the heading only
    assert (ctl.filt_phi.r, ctl.filt_theta.r) == (phi, theta)
    yaw.follow_heading(ctl, psi1)
    want = tilt_for_heading(phi, theta, wrap_angle(psi0 - psi1))
    assert ctl.filt_phi.r == pytest.approx(want[0], abs=2e-4)
    assert ctl.filt_theta.r == pytest.approx(want[1], abs=2e-4)
    # the rates turn with the same rotation (length kept)
    assert math.hypot(ctl.filt_phi.v, ctl.filt_theta.v) == pytest.approx(math.hypot(0.1, -0.2))


def test_lead_makes_a_lagging_autopilot_fly_the_shaped_turn():
    """Attitude output: the heading is sent lead_s ahead (r + lead r'); an autopilot whose heading follows its setpoint
    as a first-order lag of lead_s (PX4: 1 / MC_YAW_P = 0.36 s) then flies the shaped turn r itself: within 0.5 deg
    of it all the way, no overshoot of the target, where without the lead it trails by up to ~30 deg."""
    lead = 1.0 / 2.8
    worst = {}
    for name, lead_s in (("lead", lead), ("none", 0.0)):
        s = yaw.YawShaper(math.radians(120), math.radians(108), DT, lead_s=lead_s)
        ref = yaw.YawShaper(math.radians(120), math.radians(108), DT)
        s.reset(0.0)
        ref.reset(0.0)
        psi, w = 0.0, 0.0
        for _ in range(int(4.0 / DT)):
            sent = s.step(math.radians(90))[0]
            r = ref.step(math.radians(90))[0]
            psi += (sent - psi) / lead * DT          # the autopilot's heading: first-order lag of `lead`
            w = max(w, abs(psi - r))
            assert psi <= math.radians(90.3)
        worst[name] = math.degrees(w)
    assert worst["lead"] < 0.5 and worst["none"] > 10.0, worst
    with pytest.raises(ValueError, match="lead_s"):
        yaw.YawShaper(1.0, 1.0, DT, lead_s=-0.1)
