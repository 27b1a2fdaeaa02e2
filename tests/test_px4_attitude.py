"""PX4's attitude and rate laws (quadlink.control.px4_attitude), the one implementation behind the PID baseline's
attitude/rate stages and the bundled vehicle's PX4 inner loop: floats and arrays agree, closed forms hold."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest

from quadlink.control import px4_attitude as px4
from quadlink.core.ops import ARRAY, SCALAR

KP = px4.rate_p_gains(6.5, 6.5, 2.8, 0.4)
LIM = (3.84, 3.84, 3.49)


def _unit(v):
    n = math.sqrt(sum(c * c for c in v))
    return tuple(c / n for c in v)


def _about(axis, angle):
    s = math.sin(0.5 * angle)
    return (math.cos(0.5 * angle), axis[0] * s, axis[1] * s, axis[2] * s)


def test_floats_and_arrays_give_the_same_rate_setpoints_and_torques():
    r = random.Random(3)
    qs = [_unit([r.gauss(0, 1) for _ in range(4)]) for _ in range(64)]
    qds = [_unit([r.gauss(0, 1) for _ in range(4)]) for _ in range(64)]
    qds[0] = px4.qmul(qs[0], (0.0, 1.0, 0.0, 0.0))              # thrust vectors exactly opposite
    scalar = np.array([px4.attitude_rate_setpoint(q, qd, KP, 0.4, LIM) for q, qd in zip(qs, qds)])
    arr = px4.attitude_rate_setpoint(tuple(np.array(c) for c in zip(*qs)), tuple(np.array(c) for c in zip(*qds)),
                                     KP, 0.4, LIM, ARRAY)
    np.testing.assert_allclose(np.stack(arr, axis=1), scalar, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(scalar))
    rate, sp, acc = (np.array([[r.gauss(0, 3) for _ in range(64)] for _ in range(3)]) for _ in range(3))
    ints, inta = [[0.0] * 3 for _ in range(64)], [np.zeros(64) for _ in range(3)]
    gains = ((0.15,) * 3, (0.2,) * 3, (0.003,) * 3, (0.0,) * 3, (0.3,) * 3, 0.004)
    ta = px4.rate_pid(rate, sp, acc, inta, *gains, ARRAY)
    for i in range(64):
        ts = px4.rate_pid(rate[:, i], sp[:, i], acc[:, i], ints[i], *gains, SCALAR)
        assert ts == pytest.approx([t[i] for t in ta], abs=1e-15)
        assert ints[i] == pytest.approx([v[i] for v in inta], abs=1e-15)


def test_small_error_is_p_times_the_rotation_vector_and_tilt_comes_first():
    q = _about((0.0, 0.0, 1.0), 0.3)
    w = px4.attitude_rate_setpoint(q, px4.qmul(q, _about((1.0, 0.0, 0.0), 0.01)), KP, 0.4, LIM)
    assert w == pytest.approx((6.5 * 0.01, 0.0, 0.0), rel=1e-4, abs=1e-9)
    # a pure yaw error of 0.2 rad: the weighted yaw part, 2 sin(0.4 * 0.1) * MC_YAW_P / 0.4
    w = px4.attitude_rate_setpoint(q, px4.qmul(q, _about((0.0, 0.0, 1.0), 0.2)), KP, 0.4, LIM)
    assert w[2] == pytest.approx(2.0 * math.sin(0.4 * 0.1) * 2.8 / 0.4, rel=1e-9) and abs(w[0]) < 1e-12


def test_rate_pid_integral_factor_saturation_and_landed_freeze():
    integral = [0.0, 0.0, 0.0]
    e = math.radians(200.0)                        # i_factor = 1 - (200/400)^2 = 0.75
    px4.rate_pid((0.0,) * 3, (e, e, e), (0.0,) * 3, integral, (0.0,) * 3, (1.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                 (10.0,) * 3, 0.01, sat_pos=(False, True, False))
    assert integral == pytest.approx([0.75 * e * 0.01, 0.0, 0.75 * e * 0.01])
    before = list(integral)
    px4.rate_pid((0.0,) * 3, (e, e, e), (0.0,) * 3, integral, (0.0,) * 3, (1.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                 (10.0,) * 3, 0.01, landed=True)
    assert integral == before
