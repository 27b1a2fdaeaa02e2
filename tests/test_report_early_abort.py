"""A flight that ends before its step has two samples (an abort on the link guard right after the step started:
`link too slow to fly on`, seen with RotorPy behind real time) still writes its report: metrics.json with the
reason, the link statistics and the legs, and no step metrics (there is no step response to speak of). Before,
write_report raised in step_metrics and `fly --out` wrote nothing but a one-line complaint."""
from __future__ import annotations

import json

import numpy as np
import pytest

from quadlink.offboard.config import FlightResult
from quadlink.offboard.report import LOG_COLUMNS, PHASE_CODE, write_report


def _result(n_rows: int) -> FlightResult:
    log = np.zeros((n_rows, len(LOG_COLUMNS)))
    log[:, LOG_COLUMNS.index("phase")] = PHASE_CODE["step"]
    log[:, 0] = np.arange(n_rows) * 0.004 + 2.0                 # vehicle time [s], from the step start
    return FlightResult(code=1, reason="link too slow to fly on: round trip 156 ms", vehicle=None, log=log,
                        t_step_s=2.0, start_xyz=(0.0, 0.0, 0.0), target_xyz=(3.0, 2.0, 4.0), transitions=[],
                        stats={"ticks": n_rows},
                        legs=[{"leg": 1, "kind": "goto", "label": "", "target_ned_m": [3.0, -2.0, -4.0],
                               "t_start_s": 2.0}])


@pytest.mark.parametrize("n_rows", [0, 1])
def test_report_of_a_flight_aborted_at_its_step(tmp_path, n_rows):
    doc = write_report(_result(n_rows), tmp_path, output="rates", plots=False)
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk["reason"].startswith("link too slow")
    assert on_disk["exit_code"] == 1 and on_disk["link"] == {"ticks": n_rows}
    assert "x" not in doc and "x" not in on_disk                # no step response: no step metrics
    assert on_disk["legs"][0]["target_ned_m"] == [3.0, -2.0, -4.0]


def test_report_of_a_flown_step_keeps_its_metrics(tmp_path):
    res = _result(400)
    res.log[:, LOG_COLUMNS.index("x")] = np.linspace(0.0, 3.0, 400)    # a ramp to the target: metrics exist
    doc = write_report(res, tmp_path, output="rates", plots=False)
    assert doc["x"]["final_error"] == pytest.approx(0.0, abs=1e-9)
