"""PX4 inner loop (sim_vehicle.inner.px4 / allocator / motors): closed-form checks, then the loop on the plant."""
import math
import random

import pytest

from quadlink.core.frames import euler_to_quat, quat_to_euler
from quadlink.core.mixer import mix
from quadlink.core.model import coefficients
from quadlink.core.params import load_airframe
from inner_helpers import crossing_time, fly, hostile_float, hover_cmd, hovering

from sim_vehicle.inner import hover_for, quat
from sim_vehicle.inner.allocator import px4_achieved, px4_allocate, px4_torque_scale
from sim_vehicle.inner.motors import quadratic_thrust, quadratic_thrust_inverse
from sim_vehicle.inner.px4 import AttitudeControl, RateControl
from quadlink.core.model import PHI, PSI, THETA, Z, VX, VY, VZ


def _attitude_step(axis, angle_rad, kp, yaw_weight, t_end=2.0, dt=1e-4):
    """AttitudeControl with a perfect rate loop (pure kinematics q' = q (0, w) / 2): the time to 63.2 %."""
    ctl = AttitudeControl((kp, kp, kp), yaw_weight, (100.0, 100.0, 100.0))
    e = [0.0, 0.0, 0.0]
    e[axis] = angle_rad
    qd = euler_to_quat(*e)
    q = (1.0, 0.0, 0.0, 0.0)
    t = 0.0
    while t < t_end:
        w = ctl.update(q, qd)
        q = quat.normalize(quat.mul(q, quat.from_rotation_vector(tuple(v * dt for v in w))))
        t += dt
        if quat_to_euler(q)[axis] >= 0.632 * angle_rad:
            return t
    return math.inf


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("yaw_weight", [0.4, 1.0])
def test_attitude_p_loop_time_constant_is_one_over_p(axis, yaw_weight):
    # small-angle, perfect rate tracking: angle' = P * error, so the step reaches 1 - 1/e after 1/P; the yaw
    # weight does not change the yaw gain (setProportionalGain divides MC_YAW_P by it)
    kp = 6.5 if axis < 2 else 2.8
    t63 = _attitude_step(axis, math.radians(1.0), kp, yaw_weight)
    assert t63 == pytest.approx(1.0 / kp, rel=0.01)


def test_tilt_has_priority_over_yaw():
    # a combined tilt + yaw error: the tilt part of the rate demand (x, y) has the magnitude of the tilt error
    # alone -- the reduced attitude goes first, whatever the yaw error -- and the yaw demand comes on top
    ctl = AttitudeControl((6.5, 6.5, 2.8), 0.4, (100.0, 100.0, 100.0))
    q = (1.0, 0.0, 0.0, 0.0)
    only_roll = ctl.update(q, euler_to_quat(0.3, 0.0, 0.0))
    both = ctl.update(q, euler_to_quat(0.3, 0.0, 1.0))
    assert math.hypot(both[0], both[1]) == pytest.approx(only_roll[0], rel=1e-3)
    assert abs(both[2]) > 0.5


def test_rate_limits():
    ctl = AttitudeControl((6.5, 6.5, 2.8), 0.4, tuple(math.radians(v) for v in (220.0, 220.0, 200.0)))
    level = (1.0, 0.0, 0.0, 0.0)
    assert ctl.update(level, euler_to_quat(1.5, 0.0, 0.0))[0] == pytest.approx(math.radians(220.0))
    assert ctl.update(level, euler_to_quat(0.0, -1.5, 0.0))[1] == pytest.approx(-math.radians(220.0))
    assert ctl.update(level, euler_to_quat(0.0, 0.0, 3.0))[2] == pytest.approx(math.radians(200.0))


def test_rate_pid_with_integral_rejects_a_constant_torque():
    # pure inertia J w' = s u + d, with the rate loop at 1 kHz: steady state w = w_sp, integral = -d / s
    rc = RateControl()
    rc.set_gains((0.15,) * 3, (0.2,) * 3, (0.0,) * 3, (0.0,) * 3, (1.0,) * 3, (0.3,) * 3)
    j, s, d, dt = 7.5e-3, 1.47, 0.1, 1e-3
    w, w_sp = 0.0, 0.5
    for _ in range(20000):
        u = rc.update((w, 0.0, 0.0), (w_sp, 0.0, 0.0), (0.0, 0.0, 0.0), dt, False)[0]
        w += dt * (s * u + d) / j
    assert w == pytest.approx(w_sp, abs=1e-4)
    assert rc.integral[0] == pytest.approx(-d / s, rel=1e-3)
    # while landed, and in a saturated direction, the integral does not grow
    before = list(rc.integral)
    rc.update((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), dt, True)
    assert rc.integral == before
    rc.set_saturation((True, False, False), (False, False, False))
    rc.update((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), dt, False)
    assert rc.integral[0] <= before[0]


def test_rate_integral_limit_and_k_gain():
    rc = RateControl()
    rc.set_gains((0.15,) * 3, (0.2,) * 3, (0.003,) * 3, (0.0,) * 3, (2.0,) * 3, (0.3,) * 3)
    assert rc.kp[0] == pytest.approx(0.3) and rc.ki[0] == pytest.approx(0.4) and rc.kd[0] == pytest.approx(0.006)
    for _ in range(10000):
        rc.update((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), 1e-3, False)
    assert rc.integral == pytest.approx([0.3, 0.3, 0.3])


def test_allocator_inverts_the_mixer():
    # unsaturated: the demands give back the commanded torques and thrust, and they are the paper mixer's
    # squared rotor speeds for the same physical wrench
    af = load_airframe()
    c = coefficients(af)
    scale = px4_torque_scale(af)
    rng = random.Random(3)
    for _ in range(200):
        r, p, y = (rng.uniform(-0.1, 0.1) for _ in range(3))
        t = rng.uniform(0.35, 0.65)
        m, pos, neg = px4_allocate(r, p, y, t)
        assert not any(pos) and not any(neg)
        assert px4_achieved(m) == pytest.approx((r, p, y), abs=1e-12)
        assert sum(m) / 4 == pytest.approx(t, abs=1e-12)
        # FRD torques -> paper (U2, U3, U4) = (tau_x, -tau_y, -tau_z)
        w = mix(t * af.thrust_max_N, r * scale[0], -p * scale[1], -y * scale[2], c)
        assert [v * v / af.omega_max_rad_s ** 2 for v in w] == pytest.approx(m, abs=1e-9)


def test_allocator_saturation_keeps_roll_pitch_and_reports_it():
    m, pos, neg = px4_allocate(0.2, 0.0, 0.5, 0.95)     # full thrust: thrust is reduced, roll kept, yaw cut
    assert px4_achieved(m)[0] == pytest.approx(0.2, abs=1e-9)
    assert all(0.0 <= v <= 1.0 for v in m) and pos[2] and not pos[0]


def test_thr_mdl_fac_curve():
    for fac in (0.0, 0.3, 0.5, 1.0):
        assert quadratic_thrust(0.0, fac) == 0.0 and quadratic_thrust(1.0, fac) == pytest.approx(1.0)
        for t in (0.0, 0.1, 0.5, 0.9, 1.0):
            assert quadratic_thrust(quadratic_thrust_inverse(t, fac), fac) == pytest.approx(t, abs=1e-12)
    assert quadratic_thrust(0.5, 0.5) == pytest.approx(0.375)     # (1 - k) u + k u^2


def test_hover_throttle_hovers():
    af = load_airframe()
    from inner_helpers import defaults
    g = defaults(af.name).__getitem__
    h = hover_for("px4", af, g)
    # THR_MDL_FAC matches the plant (the airframe value): the thrust chain is linear, hover = weight / thrust_max
    assert h == pytest.approx(af.hover_throttle, rel=1e-9)
    g2 = defaults(af.name, thr_mdl_fac=0.0).__getitem__
    u = quadratic_thrust_inverse(hover_for("px4", af, g2), 0.0)
    assert quadratic_thrust(u, 0.5) == pytest.approx(af.hover_throttle, rel=1e-9)


def test_hover_equilibrium():
    ph, loop = hovering("px4")
    trace = fly(ph, lambda t: hover_cmd(loop), 3.0)
    x = trace[-1][1]
    assert abs(x[Z] - 5.0) < 0.01 and max(abs(x[i]) for i in (VX, VY, VZ)) < 1e-3
    assert max(abs(x[i]) for i in (PHI, THETA, PSI)) < 1e-4


def test_roll_step_on_the_plant():
    # the whole chain (rate loop, allocator, motor lag 20 ms): no overshoot beyond 5 %, 63 % a little after
    # 1 / MC_ROLL_P (the rate loop and the motors add lag), 90 % within 0.35 s
    ph, loop = hovering("px4")
    step = math.radians(10.0)
    trace = fly(ph, lambda t: hover_cmd(loop, (step if t >= 0.2 else 0.0, 0.0, 0.0)), 1.5)
    t63 = crossing_time(trace, PHI, 0.632 * step, 0.2)
    assert 1.0 / 6.5 < t63 < 1.4 / 6.5
    assert crossing_time(trace, PHI, 0.9 * step, 0.2) < 0.35
    assert max(x[PHI] for _, x in trace) < 1.05 * step
    assert trace[-1][1][PHI] == pytest.approx(step, abs=math.radians(0.3))


def test_mc_roll_p_changes_the_response():
    ph, loop = hovering("px4", mc_roll_p=3.0)
    step = math.radians(10.0)
    trace = fly(ph, lambda t: hover_cmd(loop, (step, 0.0, 0.0)), 1.5)
    slow = crossing_time(trace, PHI, 0.632 * step)
    assert 0.9 / 3.0 < slow < 1.4 / 3.0 and slow > 1.8 * (1.0 / 6.5)


def _px4_allocate_loops(roll, pitch, yaw, thrust):
    """px4_allocate with its sums and flags as loops over the motors: the readable form it is written out from."""
    from sim_vehicle.inner.allocator import MINIMUM_YAW_MARGIN, PX4_PITCH, PX4_ROLL, PX4_YAW, _THRUST_DOWN, _desaturate
    sp = [thrust + roll * PX4_ROLL[i] + pitch * PX4_PITCH[i] for i in range(4)]
    _desaturate(sp, _THRUST_DOWN, True)
    _desaturate(sp, PX4_ROLL)
    _desaturate(sp, PX4_PITCH)
    for i in range(4):
        sp[i] += yaw * PX4_YAW[i]
    _desaturate(sp, PX4_YAW, hi=1.0 + MINIMUM_YAW_MARGIN)
    _desaturate(sp, _THRUST_DOWN, True)
    out = [0.0 if not v > 0.0 else 1.0 if v > 1.0 else v for v in sp]
    got = px4_achieved(out)
    want = (roll, pitch, yaw)
    return (out, tuple(want[a] - got[a] > 1e-6 for a in range(3)), tuple(want[a] - got[a] < -1e-6 for a in range(3)))


def test_px4_allocate_written_out_equals_the_loop_form_bit_for_bit():
    """On 30 000 random inputs (saturating ones, ties, signed zeros, NaN, infinities among them) every demand has
    the loop form's bits and the saturation flags agree."""
    import struct
    rng = random.Random(13)
    special = (0.0, -0.0, 1.0, -1.0, 0.5, 1e-300, math.inf, -math.inf, math.nan, 2.0, 1.15, 1e308)

    def val(scale):
        return hostile_float(rng, scale, special)

    for k in range(30000):
        s = rng.choice((0.01, 0.3, 1.0, 3.0))
        a = (val(s), val(s), val(s), val(1.5))
        (m1, p1, n1), (m2, p2, n2) = px4_allocate(*a), _px4_allocate_loops(*a)
        assert [struct.pack("<d", v) for v in m1] == [struct.pack("<d", v) for v in m2], (k, a)
        assert (p1, n1) == (p2, n2), (k, a)
