"""`quadlink fly --controller pid` against `sim-vehicle --position-controller pid`: two real processes over
loopback UDP, lockstep. The PX4-style PID flies the [10, 10, 10] step through the actuator output, the flown
Table I metrics match offline `quadlink simulate --controller pid` within 2 %, and the vehicle's own LAND mode,
flown by its onboard PID, lands and disarms (the vehicle's state log is the witness)."""
from __future__ import annotations

import numpy as np
import pytest

from flyhelpers import Flight

pytestmark = pytest.mark.process


@pytest.fixture(scope="module")
def offline_pid():
    from quadlink.analysis import metrics
    from quadlink.core.params import load_airframe
    from quadlink.sim.closedloop import simulate
    return metrics.sim_metrics(simulate(load_airframe(), None, (10.0, 10.0, 10.0), 20.0, controller="pid"))


def test_pid_flies_the_step_like_simulate_and_the_vehicle_lands_with_its_onboard_pid(tmp_path, offline_pid):
    with Flight(tmp_path, "px4", "actuator", fly_extra=("--controller", "pid", "--min-step-s", "20"),
                vehicle_extra=("--position-controller", "pid")) as f:
        rc = f.wait()
        assert rc == 0, f"exit {rc}\n{f.err.text()}"
    m = f.metrics()
    for ax in "xyz":
        for key in ("rise_time_s", "settling_time_s", "overshoot_pct"):
            a, b = offline_pid[ax][key], m[ax][key]
            assert a is not None and b is not None, (ax, key, a, b)
            assert abs(b - a) <= 0.02 * abs(a) + (0.05 if key == "overshoot_pct" else 0.0), (ax, key, a, b)
    assert m["x"]["overshoot_pct"] > 5.0          # the PID's own signature, not the SMC's 0 %
    rows = f.vehicle_rows()
    xs = np.array([[float(r[3 + 8]), float(r[3 + 10]), float(r[3 + 6])] for r in rows])
    assert np.linalg.norm(xs - 10.0, axis=1).min() <= 0.1
    assert "LAND" in {r[1] for r in rows}
    assert float(rows[-1][3 + 6]) < 0.05 and rows[-1][2] == "0", rows[-1]      # landed and disarmed
