"""fly --estimator-latency-ms auto in a lockstep flight (real processes over UDP): the bundled vehicle's estimate 30 ms
late (sim-vehicle --latency-ms 30), quadlink not told the figure, finds it in flight (quadlink/offboard/delayest.py)
and reports it in the flight's metrics."""
from __future__ import annotations

import json

from testkit import flightmatrix as fm


def test_auto_finds_a_30_ms_late_estimate_in_flight(tmp_path):
    """PX4 rates (3, -2, -4): 35.7 ms at the end, first taken 0.34 s after the step start (session 18: the flight 1.36 x
    offline; told 30 ms 1.31 x, not told 1.87 x)."""
    out = tmp_path / "flight"
    o = fm.judge(fm.run_case(fm.Case("px4", "rates", "3,-2,-4", vehicle_args=("--latency-ms", "30"),
                                     fly_args=("--no-plots", "--estimator-latency-ms", "auto")), out))
    assert o.ok, f"{o.case.name}: {o.failures}\n{o.log_tail}"
    est = json.loads((out / "metrics.json").read_text())["link"]["estimator_latency"]
    assert est["mode"] == "auto" and est["accepted"] > 0
    assert abs(est["estimate_s"] - 0.030) <= 0.010, est
