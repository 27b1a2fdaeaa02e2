"""quadlink fly against a lockstep vehicle when the controller process freezes (issue 11 item 6), real processes
over UDP on 127.0.0.1: after SIGSTOP for 1.6 s (the vehicle free-runs after its 1 s lockstep timeout) and
SIGCONT, quadlink answers only the newest frame of its backlog, the vehicle takes only the answer to its current
frame, and the flight goes on to the end in lockstep.
"""
from __future__ import annotations

import os
import signal
import threading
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


class _Altitude:
    """Drains the vehicle's second (GCS) link in a thread: the newest (time_boot_ms [s], up [m], climb [m/s]) of
    its LOCAL_POSITION_NED, i.e. the vehicle's own clock and state, whatever quadlink is doing."""

    def __init__(self, conn):
        self.conn, self.last, self.stop = conn, None, False
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        asked = False
        while not self.stop:
            for m in self.conn.poll(0.02):
                ty = m.get_type()
                if not asked and ty == "HEARTBEAT" and m.get_srcComponent() == 1:
                    for msg_id in (32, 30):                 # LOCAL_POSITION_NED, ATTITUDE every 4 ms on this link
                        self.conn.send(self.conn.mav.command_long_encode(m.get_srcSystem(), 1, 511, 0, msg_id,
                                                                         4000, 0, 0, 0, 0, 0))
                    asked = True
                elif ty == "LOCAL_POSITION_NED":
                    self.last = (m.time_boot_ms / 1000.0, -m.z, -m.vz)

    def wait(self, cond, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self.last
            if s is not None and cond(s):
                return s
            time.sleep(0.002)
        return None

    def close(self):
        self.stop = True
        self.t.join(2)


@pytest.mark.realtime
def test_freeze_in_a_climb_ends_within_1_m_of_the_target(tmp_path):
    """issue 14: a real-time PX4 vehicle (its own inner loops) and `quadlink fly --output attitude`, a 4 m climb;
    quadlink is SIGSTOPped when the vehicle climbs through 1 m (still accelerating) and SIGCONTed after 0.6 s of
    the *vehicle's* time. The autopilot flies the last attitude and thrust for the whole freeze (PX4 until
    COM_OF_LOSS_T), so the setpoint must be safe to hold: the vehicle ends within 1 m of the target path (the
    vertical line, so: at most 1 m above the target). Before offboard/freeze.py (and the clock fix) it went 4.9 m past
    (docs/flying-real-vehicles.md section 11)."""
    step_m = 4.0
    with Flight(tmp_path, "px4", "attitude", lockstep=False, monitor=True,
                fly_extra=("--target", "0", "0", f"{step_m:g}", "--hold", "1.5")) as f:
        alt = _Altitude(f.monitor_conn)
        try:
            assert alt.wait(lambda s: True, 60) is not None, "no LOCAL_POSITION_NED on the vehicle's second link"
            assert f.err.wait_for("offboard -> step", 90) is not None, f.err.text()
            z0 = alt.last[1]
            s = alt.wait(lambda s: s[1] - z0 > 1.0, 30)
            assert s is not None, f.err.text()
            os.kill(f.fly.pid, signal.SIGSTOP)
            try:
                frozen_at = alt.last
                resumed = alt.wait(lambda s: s[0] - frozen_at[0] >= 0.6, 30)
            finally:
                os.kill(f.fly.pid, signal.SIGCONT)
            assert resumed is not None, "the vehicle's clock did not advance 0.6 s"
            rc = f.wait()
            text = f.err.text()
        finally:
            alt.close()
    assert rc == 0, text[-3000:]
    assert frozen_at[2] > 1.0, frozen_at                     # it froze in the climb
    m = f.metrics()
    assert m["link"]["stalls"] >= 1, m["link"]               # and quadlink saw the freeze
    up = [float(r[3 + 6]) for r in f.vehicle_rows()]         # the vehicle's own log: model state z (up) per period
    past_m = max(up) - (up[0] + step_m)
    assert past_m < 1.0, f"{past_m:.2f} m past the target after a 0.6 s freeze at {frozen_at}"
