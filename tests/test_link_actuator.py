import math

import pytest

from quadlink.core.actuator import denormalize, normalize, normalized_to_thrust, thrust_to_normalized
from quadlink.core.params import load_airframe

AF = load_airframe()


def test_round_trip_and_frd_signs():
    u = (0.6 * AF.thrust_max_N, 0.3 * AF.torque_max_roll_N_m, -0.2 * AF.torque_max_roll_N_m, 0.1 * AF.torque_max_yaw_N_m)
    c = normalize(u, AF)
    # FRD: roll = U2, pitch = -U3, yaw = -U4 (quadlink.core.frames)
    assert c == pytest.approx((0.3, 0.2, -0.1, 0.6))
    assert denormalize(c, AF) == pytest.approx(u)


def test_hover_throttle_is_linear_in_force():
    assert thrust_to_normalized(AF.weight_N, AF) == pytest.approx(AF.hover_throttle)
    assert normalized_to_thrust(AF.hover_throttle, AF) == pytest.approx(AF.weight_N)
    assert 0.45 < AF.hover_throttle < 0.55


def test_saturation_and_rejection():
    assert normalize((1e3, 1e3, -1e3, 1e3), AF) == (1.0, 1.0, -1.0, 1.0)
    for bad in ((math.nan, 0, 0, 0.5), (0, 0, 0, 1.5), (0, 0, 0, -0.1), (2, 0, 0, 0.5), (0, 0, math.inf, 0.5)):
        with pytest.raises(ValueError):
            denormalize(bad, AF)
