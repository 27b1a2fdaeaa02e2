"""Mixer: the exact inverse of eqs (19)-(20) inside the rotor envelope, and its two saturation modes."""
import random

import numpy as np
import pytest

from quadlink.core.mixer import mix
from quadlink.core.model import coefficients, rotor_inputs
from quadlink.core.ops import ARRAY
from quadlink.core.params import load_airframe

AF = load_airframe()
C = coefficients(AF)
WMAX = AF.omega_max_rad_s
TMAX = AF.thrust_max_N


def test_round_trip_rotor_speeds_to_U_and_back():
    """w -> (19),(20) -> U -> mix -> w for random feasible rotor speeds, both modes."""
    rng = random.Random(11)
    for _ in range(200):
        w = [rng.uniform(0.0, WMAX) for _ in range(4)]
        u1, u2, u3, u4, _ = rotor_inputs(w, C)
        for mode in ("clip", "attitude_priority"):
            back = mix(u1, u2, u3, u4, C, mode)
            assert max(abs(a - b) for a, b in zip(back, w)) < 1e-6 * WMAX, (mode, w, back)


def test_round_trip_U_to_rotor_speeds_and_back():
    rng = random.Random(12)
    for _ in range(200):
        u1 = rng.uniform(0.3, 0.7) * TMAX
        u2, u3 = rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)
        u4 = rng.uniform(-0.01, 0.01)
        got = rotor_inputs(mix(u1, u2, u3, u4, C), C)[:4]
        assert got == pytest.approx((u1, u2, u3, u4), rel=1e-9, abs=1e-12)


def test_hover_thrust_gives_hover_speed_on_every_rotor():
    w = mix(AF.weight_N, 0.0, 0.0, 0.0, C)
    assert w == pytest.approx([AF.omega_hover_rad_s] * 4, rel=1e-12)


def test_clip_mode_saturates_each_rotor_to_the_envelope():
    w = mix(2.0 * TMAX, 0.0, 0.0, 0.0, C, "clip")
    assert w == pytest.approx([WMAX] * 4)
    w = mix(-1.0, 0.0, 0.0, 0.0, C, "clip")
    assert w == (0.0, 0.0, 0.0, 0.0)
    # clipping at full thrust destroys the requested roll torque
    u = rotor_inputs(mix(TMAX, 0.3, 0.0, 0.0, C, "clip"), C)
    assert abs(u[1]) < 0.6 * 0.3


def test_attitude_priority_keeps_roll_and_pitch_when_thrust_saturates():
    """Priorities roll/pitch > thrust > yaw: at a saturated collective the roll/pitch torques are delivered
    exactly, the thrust is the closest feasible, and yaw gets the room that is left."""
    u2, u3, u4 = 0.3, -0.2, 0.005
    for u1 in (0.98 * TMAX, 1.5 * TMAX, 0.01):          # collective too high and too low
        w = mix(u1, u2, u3, u4, C, "attitude_priority")
        assert all(0.0 <= v <= WMAX + 1e-9 for v in w)
        got = rotor_inputs(w, C)
        assert got[1:3] == pytest.approx((u2, u3), rel=1e-9), u1
        assert got[0] <= TMAX + 1e-9
        assert 0.0 <= got[3] <= u4 + 1e-15                 # yaw reduced (never reversed), possibly to 0
    # with room, yaw is delivered in full and thrust untouched
    got = rotor_inputs(mix(0.5 * TMAX, u2, u3, u4, C, "attitude_priority"), C)
    assert got[:4] == pytest.approx((0.5 * TMAX, u2, u3, u4), rel=1e-9)


def test_attitude_priority_gives_up_yaw_before_thrust_and_roll_pitch():
    """A yaw demand beyond what fits at hover (the whole 0.154 N m) is cut back; thrust and roll/pitch stay."""
    u1, u2, u3, u4 = AF.weight_N, 0.1, -0.05, 0.2
    got = rotor_inputs(mix(u1, u2, u3, u4, C, "attitude_priority"), C)
    assert got[:3] == pytest.approx((u1, u2, u3), rel=1e-9)
    assert 0.0 < got[3] < u4
    w = mix(u1, u2, u3, u4, C, "attitude_priority")
    assert max(w) == pytest.approx(WMAX) or min(w) == pytest.approx(0.0, abs=1e-6)   # used all the room
    got = rotor_inputs(mix(u1, u2, u3, -u4, C, "attitude_priority"), C)
    assert got[3] == pytest.approx(-rotor_inputs(mix(u1, u2, u3, u4, C), C)[3], rel=0.2) and got[3] < 0


def test_array_path_equals_float_path():
    rng = np.random.default_rng(5)
    n = 64
    u = [rng.uniform(-0.2, 1.3, n) * TMAX, rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-0.03, 0.03, n)]
    for mode in ("clip", "attitude_priority"):
        wa = mix(*u, C, mode, ops=ARRAY)
        for k in range(n):
            ws = mix(u[0][k], u[1][k], u[2][k], u[3][k], C, mode)
            assert [wa[i][k] for i in range(4)] == pytest.approx(ws, rel=1e-12, abs=1e-12)


def test_unknown_mode_is_rejected_by_name():
    with pytest.raises(ValueError, match="bogus"):
        mix(1.0, 0.0, 0.0, 0.0, C, "bogus")


def test_float_fast_path_is_bit_identical_to_the_ops_path():
    from quadlink.core.ops import SCALAR

    class Generic(SCALAR):          # not `SCALAR` itself: forces the generic (array-capable) code
        pass

    rng = random.Random(13)
    for _ in range(5000):
        u = (rng.uniform(-0.3, 1.4) * TMAX, rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-0.3, 0.3))
        if rng.random() < 0.2:
            u = (u[0], 0.0, u[2], 0.0)
        assert mix(*u, C) == mix(*u, C, ops=Generic), u
