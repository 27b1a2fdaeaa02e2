"""sim_vehicle.estimator: the telemetry's state is the physics state --latency-ms ago, plus seeded noise."""
import math
import statistics

import pytest

from quadlink.core.model import PHI, X
from quadlink.core.params import load_airframe

from sim_vehicle.estimator import Estimator
from sim_vehicle.physics import Physics


def _rolling(latency_ms=0.0, sigmas=(), seed=0):
    ph = Physics(load_airframe(), 0.001, seed)
    est = Estimator(ph, latency_ms, sigmas)
    return ph, est


def test_latency_reports_the_state_of_latency_ago():
    ph, est = _rolling(latency_ms=20.0)
    seen = {}
    for k in range(1, 301):            # a state that changes every step: roll = k * 1e-3 rad
        ph.x[PHI] = 0.0
        ph.step()
        ph.x[PHI] = k * 1e-3
        ph.history[-1] = (ph.history[-1][0], tuple(ph.x), ph.history[-1][2])
        seen[k] = est.state(k * 1000)[0][PHI]
    for k in (50, 120, 300):
        assert seen[k] == pytest.approx((k - 20) * 1e-3, abs=1e-12)
    ph2, est2 = _rolling()
    ph2.x[PHI] = 0.123
    assert est2.state(0)[0][PHI] == 0.123                      # no latency: the state itself


def test_noise_has_the_given_sigma_is_shared_per_instant_and_seeded():
    ph, est = _rolling(sigmas=(0.1, 0.0, 0.01))
    xs = [est.state(t)[0][X] for t in range(0, 4_000_000, 1000)]
    assert statistics.pstdev(xs) == pytest.approx(0.1, rel=0.05) and abs(statistics.fmean(xs)) < 0.01
    assert est.state(5_000_000) is est.state(5_000_000)          # one draw per instant, for every message
    a = [Estimator(Physics(load_airframe(), 0.001, 7), 0.0, (0.1,)).state(t)[0][X] for t in range(0, 5000, 1000)]
    b = [Estimator(Physics(load_airframe(), 0.001, 7), 0.0, (0.1,)).state(t)[0][X] for t in range(0, 5000, 1000)]
    assert a == b


def test_bad_values_are_refused_in_one_line():
    with pytest.raises(ValueError, match="-1"):
        _rolling(latency_ms=-1.0)
    with pytest.raises(ValueError, match="nan"):
        _rolling(sigmas=(math.nan,))
