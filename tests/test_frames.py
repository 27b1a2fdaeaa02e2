"""The one frame boundary (quadlink/core/frames.py): paper NWU/FLU <-> NED/FRD, checked against rotation matrices."""
import math
import random

import numpy as np
import pytest

from quadlink.core import frames
from quadlink.core.model import N_STATE, P, PHI, PSI, Q, R, THETA, VX, VY, VZ, X, Y, Z

T = np.diag([1.0, -1.0, -1.0])


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _R(e):
    return _rz(e[2]) @ _ry(e[1]) @ _rx(e[0])


def _quat_R(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _angles(rng):
    return (rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-3.1, 3.1))


def test_euler_flip_is_the_matrix_conjugation_T_R_T():
    """R_NED = T R_paper T (frames.md mapping A), and flip_euler gives exactly its ZYX angles."""
    rng = random.Random(1)
    for _ in range(100):
        e = _angles(rng)
        ned = frames.flip_euler(*e)
        np.testing.assert_allclose(_R(ned), T @ _R(e) @ T, atol=1e-12)


def test_flips_are_involutions():
    rng = random.Random(2)
    for _ in range(50):
        e = _angles(rng)
        back = frames.flip_euler(*frames.flip_euler(*e))
        assert back == pytest.approx(e, abs=1e-12)
        v = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-5, 5))
        assert frames.flip_vec(frames.flip_vec(v)) == v
        q = frames.euler_to_quat(*e)
        assert frames.flip_quat(frames.flip_quat(q)) == q


def test_quaternion_euler_round_trip_and_matrix():
    rng = random.Random(3)
    for _ in range(100):
        e = _angles(rng)
        q = frames.euler_to_quat(*e)
        assert sum(v * v for v in q) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(_quat_R(q), _R(e), atol=1e-12)
        assert frames.quat_to_euler(q) == pytest.approx(e, abs=1e-9)


def test_quaternion_flip_agrees_with_euler_flip():
    rng = random.Random(4)
    for _ in range(100):
        e = _angles(rng)
        q_ned = frames.flip_quat(frames.euler_to_quat(*e))
        np.testing.assert_allclose(_quat_R(q_ned), _R(frames.flip_euler(*e)), atol=1e-12)


def test_paper_state_round_trips_through_ned():
    rng = random.Random(5)
    for _ in range(50):
        s = [rng.uniform(-3, 3) for _ in range(N_STATE)]
        s[PHI], s[THETA], s[PSI] = _angles(rng)
        ned = frames.ned_from_paper_state(s)
        back = frames.paper_state_from_ned(ned["pos_ned_m"], ned["vel_ned_m_s"], ned["euler_ned_rad"],
                                           ned["rates_frd_rad_s"])
        for i in (PHI, P, THETA, Q, PSI, R, Z, VZ, X, VX, Y, VY):
            assert back[i] == pytest.approx(s[i], abs=1e-12), i


def test_papers_target_in_ned_and_its_physical_meanings():
    s = [0.0] * N_STATE
    s[X], s[Y], s[Z] = 10.0, 10.0, 10.0
    assert frames.ned_from_paper_state(s)["pos_ned_m"] == (10.0, -10.0, -10.0)     # up is -D
    # paper theta > 0 is nose down (thrust toward +x); PX4 pitch > 0 is nose up
    assert frames.flip_euler(0.0, 0.2, 0.0)[1] == pytest.approx(-0.2)
    # paper yaw is CCW from above (toward +y = West); NED yaw is CW (toward East)
    assert frames.flip_euler(0.0, 0.0, 0.5)[2] == pytest.approx(-0.5)
    # gravity: paper z'' = -g is +g along Down
    assert frames.flip_vec((0.0, 0.0, -9.81))[2] == pytest.approx(9.81)
    # the body thrust axis: +z_b (FLU) is -z (FRD), and R maps it consistently
    e = (0.3, -0.2, 1.0)
    up_body_in_world = _R(e) @ np.array([0, 0, 1.0])
    np.testing.assert_allclose(T @ up_body_in_world, _R(frames.flip_euler(*e)) @ np.array([0, 0, -1.0]), atol=1e-12)


def test_wrap_pi_range():
    for a in (-10.0, -math.pi, -1.0, 0.0, 1.0, math.pi, 7.0):
        w = frames.wrap_pi(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)
