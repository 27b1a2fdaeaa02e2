"""Wall-clock checks on a lockstep vehicle (quadlink/offboard/loop.py): the link guard's round trip, the staleness.

The link guard's round-trip limit judges real-time links only (quadlink/offboard/linkguard.py).

A lockstep vehicle's clock waits for quadlink's answers, so a TIMESYNC round trip that is slow in wall time (two
processes scheduled on a loaded host: the demo aborted once at 164 ms > 150 ms in two CI clones side by side, load
~15) delays nothing the vehicle flies. The guard still probes and reports the round trip there. Both flights below
ask a limit no loopback round trip can meet (1 us), over real UDP: the lockstep one must fly its step and report
the round trips it measured; the real-time one must abort for the link, as it would on a real vehicle.
"""
from __future__ import annotations

import os
import signal
import time

from faultkit import procs, start_pair  # noqa: F401 (fixture)

LIMIT = ["--max-rtt-ms", "0.001"]       # 1 us
STEP = ["--target", "1", "0", "2", "--hold", "20"]  # paper frame (z up); a lockstep hold of 20 s: ~3 s of wall, >= 3 probes


def test_lockstep_flight_is_not_judged_on_wall_clock_round_trips(tmp_path, procs):
    fly, veh, gcs = start_pair(tmp_path, procs, veh_args=("--lockstep",), gcs=False,
                               fly_args=[*STEP, *LIMIT])
    rc = fly.wait(120.0)
    text = fly.text()
    assert rc == 0, text[-3000:]
    assert "link too slow" not in text
    link = fly.metrics()["link"]
    assert link["timesync_replies"] >= 3, link                  # the guard measured the round trip ...
    assert link["rtt_median_ms"] > 0.001, link                  # ... above the limit, and the flight went on


def test_real_time_flight_aborts_on_the_same_round_trip_limit(tmp_path, procs):
    fly, veh, gcs = start_pair(tmp_path, procs, gcs=False, report=False,
                               fly_args=[*STEP, *LIMIT])
    rc = fly.wait(60.0)
    text = fly.text()
    assert rc != 0 and "link too slow to fly on" in text, text[-3000:]


# Without --stale-s the staleness limit on a lockstep vehicle is LOCKSTEP_STALE_S (1 s, its default --lockstep-timeout):
# before that a gap in its frames means the host did not schedule it, and its clock waited with it (CI pair at
# d7aa78a, load ~15: a lockstep flight aborted 'telemetry stale ... 0.52 s (limit 0.5 s)'). A vehicle that is gone
# is still caught: here a vehicle SIGSTOPped 0.7 s (a starved process) is flown on to the end, one stopped 3 s is not
# (an explicit --stale-s is kept: tests/test_fly_faults.py kills a lockstep vehicle with --stale-s 0.5).
def _stopped_mid_hold(tmp_path, procs, stop_s):
    fly, veh, gcs = start_pair(tmp_path, procs, veh_args=("--lockstep",), gcs=False, report=False,
                               fly_args=["--target", "1", "0", "2", "--hold", "60", "--max-rtt-ms", "0"])  # ~3 s of wall
    fly.wait_for(r"step -> hold", 60.0)
    os.kill(veh.p.pid, signal.SIGSTOP)
    try:
        time.sleep(stop_s)
    finally:
        os.kill(veh.p.pid, signal.SIGCONT)
    return fly.wait(120.0), fly.text()


def test_lockstep_vehicle_starved_for_0_7_s_is_flown_on(tmp_path, procs):
    rc, text = _stopped_mid_hold(tmp_path, procs, 0.7)
    assert rc == 0 and "telemetry stale" not in text, text[-3000:]


def test_lockstep_vehicle_gone_for_3_s_is_caught_after_1_s(tmp_path, procs):
    rc, text = _stopped_mid_hold(tmp_path, procs, 3.0)
    assert rc != 0 and "telemetry stale" in text and "(limit 1 s)" in text, text[-3000:]
