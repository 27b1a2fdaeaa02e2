"""ArduPilot inner loop (sim_vehicle.inner.ardupilot / allocator / motors): closed-form checks, then on the plant."""
import math
import random

import pytest

from quadlink.core.model import PHI, PSI, THETA, VX, VY, VZ, Z
from quadlink.core.params import load_airframe
from inner_helpers import crossing_time, defaults, fly, hostile_float, hover_cmd, hovering

from sim_vehicle.inner import hover_for
from sim_vehicle.inner.allocator import AP_PITCH, AP_ROLL, AP_YAW, ap_mix
from sim_vehicle.inner.ardupilot import ACPID, input_shaping_angle, input_shaping_ang_vel, sqrt_controller
from sim_vehicle.inner.motors import ap_actuator_to_thrust, ap_thrust_to_actuator, quadratic_thrust


def test_sqrt_controller_linear_then_sqrt_and_continuous():
    p, a = 4.5, math.radians(55.0)           # ATC_ANG_RLL_P, ATC_ACCEL_R_MAX / 2 in rad/s^2
    ld = a / (p * p)                         # where the linear part ends
    assert sqrt_controller(0.5 * ld, p, a, 0.0) == pytest.approx(0.5 * ld * p)
    e = 3.0 * ld
    assert sqrt_controller(e, p, a, 0.0) == pytest.approx(math.sqrt(2.0 * a * (e - 0.5 * ld)))
    for s in (1.0, -1.0):                    # value and slope continuous at the joint, odd function
        lo, hi = sqrt_controller(s * (ld - 1e-9), p, a, 0.0), sqrt_controller(s * (ld + 1e-9), p, a, 0.0)
        assert lo == pytest.approx(hi, abs=1e-7)
        h = 1e-6
        slope_in = (sqrt_controller(s * ld, p, a, 0.0) - sqrt_controller(s * (ld - h), p, a, 0.0)) / (s * h)
        slope_out = (sqrt_controller(s * (ld + h), p, a, 0.0) - sqrt_controller(s * ld, p, a, 0.0)) / (s * h)
        assert slope_in == pytest.approx(p, rel=1e-3) and slope_out == pytest.approx(p, rel=1e-3)
    assert sqrt_controller(-e, p, a, 0.0) == pytest.approx(-sqrt_controller(e, p, a, 0.0))
    assert sqrt_controller(1e-3, p, a, 0.01) <= 1e-3 / 0.01      # never overshoots the error in one step


@pytest.mark.parametrize("accel_cdeg", [110000.0, 27000.0])
def test_input_shaping_respects_the_acceleration_limit(accel_cdeg):
    # a 60 deg step in the attitude input: the target rate changes by at most ATC_ACCEL_x_MAX * dt per step,
    # and the target angle arrives without overshoot
    amax, dt, tc = math.radians(accel_cdeg / 100.0), 0.0025, 0.15
    angle, rate, goal = 0.0, 0.0, math.radians(60.0)
    peak = 0.0
    for _ in range(4000):
        new = input_shaping_angle(goal - angle, tc, amax, rate, 0.0, 0.0, dt)
        assert abs(new - rate) <= amax * dt * (1 + 1e-9)
        rate = new
        angle += rate * dt
        peak = max(peak, angle)
    assert angle == pytest.approx(goal, abs=1e-4) and peak <= goal * 1.005


def test_input_shaping_rates_slew_at_the_limit():
    amax, dt = math.radians(1100.0), 0.001
    r, steps = 0.0, 0
    while r < 2.0:
        r = input_shaping_ang_vel(r, 2.0, amax, dt)
        steps += 1
    assert steps == math.ceil(2.0 / (amax * dt))


def test_ac_pid_integral_rejects_a_constant_torque_and_respects_limits():
    pid = ACPID(0.25, 0.25, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
    j, s, d, dt, w = 7.5e-3, 0.737, 0.05, 1e-3, 0.0
    for _ in range(20000):
        u = pid.update_all(0.5, w, dt, False)
        w += dt * (s * u + d) / j
    assert w == pytest.approx(0.5, abs=1e-4) and pid.integrator == pytest.approx(-d / s, rel=1e-3)
    pid.reset()
    for _ in range(100000):
        pid.update_all(1.0, 0.0, dt, False)
    assert pid.integrator == pytest.approx(0.5)                    # IMAX
    before = pid.integrator
    pid.update_all(1.0, 0.0, dt, True)                             # limited: may only shrink
    assert pid.integrator == before


def test_mixer_round_trip_unsaturated():
    rng = random.Random(5)
    for _ in range(200):
        r, p, y = (rng.uniform(-0.1, 0.1) for _ in range(3))
        t = rng.uniform(0.3, 0.7)
        m, lim, upper = ap_mix(r, p, y, t, t, 200)
        assert not any(lim) and not upper
        got = [sum(m[i] * f[i] for i in range(4)) / sum(f[i] * f[i] for i in range(4)) for f in (AP_ROLL, AP_PITCH, AP_YAW)]
        assert got == pytest.approx([r, p, y], abs=1e-12) and sum(m) / 4 == pytest.approx(t, abs=1e-12)


def test_mixer_keeps_roll_and_limits_yaw_to_the_headroom():
    # full roll leaves no room: yaw gets only MOT_YAW_HEADROOM (200 -> 0.2) and is reported limited
    m, lim, upper = ap_mix(1.0, 0.0, 1.0, 0.5, 0.5, 200)
    assert lim[2] and all(0.0 <= v <= 1.0 for v in m)
    assert m[3] - m[1] == pytest.approx(1.0)                               # roll kept whole (0.5 * 2)
    yaw = sum(m[i] * AP_YAW[i] for i in range(4)) / sum(f * f for f in AP_YAW)
    assert yaw == pytest.approx(0.2, abs=1e-9)


def test_mot_thst_expo_curve_hits_its_endpoints_and_inverts():
    for expo in (0.0, 0.3, 0.65, 1.0):
        assert ap_thrust_to_actuator(0.0, expo, 0.15, 0.95) == pytest.approx(0.15)
        assert ap_thrust_to_actuator(1.0, expo, 0.15, 0.95) == pytest.approx(0.95)
        for t in (0.1, 0.5, 0.9):
            a = ap_thrust_to_actuator(t, expo, 0.15, 0.95)
            assert ap_actuator_to_thrust(a, expo, 0.15, 0.95) == pytest.approx(t, abs=1e-12)


def test_mot_thst_hover_hovers():
    af = load_airframe()
    g = defaults(af.name).__getitem__
    h = hover_for("ardupilot", af, g)
    a = ap_thrust_to_actuator(h, g("mot_thst_expo"), g("mot_spin_min"), g("mot_spin_max"))
    assert quadratic_thrust(a, g("sim_mot_fac")) == pytest.approx(af.hover_throttle, rel=1e-9)
    assert 0.3 < h < 0.6


def test_hover_equilibrium():
    ph, loop = hovering("ardupilot")
    trace = fly(ph, lambda t: hover_cmd(loop), 3.0)
    x = trace[-1][1]
    assert abs(x[Z] - 5.0) < 0.01 and max(abs(x[i]) for i in (VX, VY, VZ)) < 1e-3
    assert max(abs(x[i]) for i in (PHI, THETA, PSI)) < 1e-4


def test_angle_boost_makes_up_for_the_tilt():
    # held at 20 deg roll with the hover demand: without ATC_ANGLE_BOOST the vertical thrust is cos(20 deg) =
    # 94 % of the weight; with it the demand is divided by cos(20 deg), and what is left is the thrust chain's
    # non-linearity (MOT_THST_EXPO over MOT_SPIN_MIN..MAX against the plant's curve), a third of the deficit
    vz = {}
    for boost in (1, 0):
        ph, loop = hovering("ardupilot", atc_angle_boost=boost)
        vz[boost] = fly(ph, lambda t: hover_cmd(loop, (math.radians(20.0), 0.0, 0.0)), 2.0)[-1][1][VZ]
    assert vz[0] < -0.8 and abs(vz[1]) < 0.4 * abs(vz[0])


def test_roll_and_yaw_steps_on_the_plant():
    ph, loop = hovering("ardupilot")
    step = math.radians(10.0)
    trace = fly(ph, lambda t: hover_cmd(loop, (step, 0.0, 0.0)), 2.0)
    assert crossing_time(trace, PHI, 0.9 * step) < 0.4 and max(x[PHI] for _, x in trace) < 1.05 * step
    ph, loop = hovering("ardupilot")
    ys = math.radians(30.0)
    trace = fly(ph, lambda t: hover_cmd(loop, (0.0, 0.0, ys)), 4.0)
    assert crossing_time(trace, PSI, 0.9 * ys) < 0.7 and max(x[PSI] for _, x in trace) < 1.05 * ys


def test_input_tc_changes_the_response():
    step = math.radians(10.0)
    ph, loop = hovering("ardupilot")
    fast = crossing_time(fly(ph, lambda t: hover_cmd(loop, (step, 0.0, 0.0)), 2.0), PHI, 0.9 * step)
    ph, loop = hovering("ardupilot", atc_input_tc=0.5)
    slow = crossing_time(fly(ph, lambda t: hover_cmd(loop, (step, 0.0, 0.0)), 2.0), PHI, 0.9 * step)
    assert slow > 1.8 * fast


def _ap_mix_loops(roll, pitch, yaw, throttle, throttle_avg_max, yaw_headroom):
    """AP_MotorsMatrix::output_armed_stabilizing as loops over the motors: the readable form ap_mix is written out from."""
    lim_r = lim_p = lim_y = upper = False
    if throttle <= 0.0:
        throttle = 0.0
    if throttle >= 1.0:
        throttle, upper = 1.0, True
    avg_max = min(max(throttle_avg_max, throttle), 1.0)
    best = min(0.5, avg_max)
    rp = [roll * AP_ROLL[i] + pitch * AP_PITCH[i] for i in range(4)]
    rp_low, rp_high = min(rp), max(rp)
    yaw_allowed = 1.0
    for i in range(4):
        f = AP_YAW[i]
        t = best + rp[i]
        room = 1.0 - t if f > 0.0 else t
        yaw_allowed = min(yaw_allowed, max(room, 0.0) / abs(f))
    if rp_high - rp_low > 1.0 or avg_max < -rp_low:
        lim_r = lim_p = True
    yaw_allowed = max(yaw_allowed, yaw_headroom * 0.001)
    if abs(yaw) > yaw_allowed:
        yaw = max(-yaw_allowed, min(yaw_allowed, yaw))
        lim_y = True
    rpy = [rp[i] + yaw * AP_YAW[i] for i in range(4)]
    lo, hi = min(rpy), max(rpy)
    scale = 1.0
    if hi - lo > 1.0:
        scale = 1.0 / (hi - lo)
    if avg_max + lo < 0.0:
        scale = min(scale, -avg_max / lo)
    hi, lo = hi * scale, lo * scale
    best = -lo
    adj = throttle - best
    if scale < 1.0:
        lim_r = lim_p = lim_y = True
        upper = upper or adj > 0.0
        adj = 0.0
    elif adj < 0.0:
        adj = 0.0
    elif adj > 1.0 - (best + hi):
        adj = 1.0 - (best + hi)
        upper = True
    base = best + adj
    out = [min(max(base + scale * v, 0.0), 1.0) for v in rpy]
    return out, (lim_r, lim_p, lim_y), upper


def test_ap_mix_written_out_equals_the_loop_form_bit_for_bit():
    """ap_mix is unrolled over the 4 motors for speed: on 40 000 random inputs (saturating ones, exact ties, signed
    zeros, NaN and infinities among them) every demand has the loop form's bits, and the limit flags agree."""
    import struct
    rng = random.Random(12)
    special = (0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 1e-300, math.inf, -math.inf, math.nan, 2.0, 0.999999, 1e308)

    def val(scale):
        return hostile_float(rng, scale, special)

    for k in range(40000):
        s = rng.choice((0.01, 0.3, 1.0, 3.0))
        a = (val(s), val(s), val(s), val(1.5), val(1.5), rng.choice((0.0, 200.0, val(2000.0))))
        (m1, lim1, up1), (m2, lim2, up2) = ap_mix(*a), _ap_mix_loops(*a)
        assert [struct.pack("<d", v) for v in m1] == [struct.pack("<d", v) for v in m2], (k, a)
        assert (lim1, up1) == (lim2, up2), (k, a)
