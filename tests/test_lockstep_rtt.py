"""The link guard's round-trip limit judges real-time links only (quadlink/offboard/linkguard.py, loop.py).

A lockstep vehicle's clock waits for quadlink's answers, so a TIMESYNC round trip that is slow in wall time (two
processes scheduled on a loaded host: the demo aborted once at 164 ms > 150 ms in two CI clones side by side, load
~15) delays nothing the vehicle flies. The guard still probes and reports the round trip there. Both flights below
ask a limit no loopback round trip can meet (1 us), over real UDP: the lockstep one must fly its step and report
the round trips it measured; the real-time one must abort for the link, as it would on a real vehicle.
"""
from __future__ import annotations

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
