"""quadlink fly against a lockstep vehicle when the controller process freezes (issue 11 item 6), real processes
over UDP on 127.0.0.1: after SIGSTOP for 1.6 s (the vehicle free-runs after its 1 s lockstep timeout) and
SIGCONT, quadlink answers only the newest frame of its backlog, the vehicle takes only the answer to its current
frame, and the flight goes on to the end in lockstep.
"""
from __future__ import annotations

import os
import signal
import time

import pytest

from flyhelpers import Flight

pytestmark = pytest.mark.process


def test_frozen_controller_answers_only_the_newest_frame_and_the_flight_completes(tmp_path):
    with Flight(tmp_path, "px4", "attitude", fly_extra=("--target", "0", "0", "2", "--hold", "6")) as f:
        assert f.err.wait_for("step -> hold", 90) is not None, f.err.text()
        os.kill(f.fly.pid, signal.SIGSTOP)
        time.sleep(1.6)
        os.kill(f.fly.pid, signal.SIGCONT)
        rc = f.wait()
        text = f.err.text()
    assert rc == 0, text[-3000:]
    link = f.metrics()["link"]
    # the frames the vehicle sent while it free-ran (0.6 s at 250 Hz) were skipped, not answered one by one
    assert link["stale_frames_skipped"] >= 50, link


@pytest.mark.parametrize("output", ["attitude", "actuator"])
def test_controller_slower_than_the_vehicle_rate_still_answers_every_frame(tmp_path, output):
    """quadlink at 100 Hz against a 250 Hz lockstep vehicle: between its ticks it re-sends its last setpoint,
    stamped with the frame it answers, so every frame is answered and the flight completes."""
    with Flight(tmp_path, "px4", output, fly_extra=("--target", "0", "0", "1", "--hold", "1",
                                                    "--rate-hz", "100")) as f:
        rc = f.wait()
        text = f.err.text()
    assert rc == 0, text[-3000:]
    link = f.metrics()["link"]
    assert link["setpoints"] >= 2 * link["ticks"], link      # 250 Hz frames, 100 Hz controller ticks
