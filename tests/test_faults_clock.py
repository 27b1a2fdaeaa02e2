"""A hostile sender with the vehicle's ids and a wrong *clock* during a flight (real processes, real UDP): well-formed,
plausible ATTITUDE + LOCAL_POSITION_NED pairs stamped far ahead of the vehicle's time_boot_ms (2**32 - 1 ms) or back
to a time that is not a reboot (the real stream goes on), from testkit.fuzz_clock next to a real sim-vehicle.
quadlink must refuse them (counted, a rate-limited log line), keep its time base and complete the flight.
Before (session 6): real time aborted on the tick-rate watchdog ("4.29e6 s"), lockstep on "telemetry stale".
"""
from __future__ import annotations

import json
import re
import subprocess

import pytest

from conftest import PYTHON, start_process, stop_process
from faultkit import procs, start_pair  # noqa: F401 (fixture)

SPOOF_REASONS = ("ATTITUDE time_boot_ms jumps ahead", "ATTITUDE time_boot_ms goes back")


def spoof(tmp, port: int, times_ms, count: int, rate: float, *extra) -> dict:
    log = tmp / "fuzz_clock.log"
    with open(log, "wb") as f:
        p = start_process([PYTHON, "-m", "testkit.fuzz_clock", "--target", f"127.0.0.1:{port}",
                           "--time-ms", ",".join(map(str, times_ms)), "--count", str(count), "--rate", str(rate),
                           *extra], stdout=f, stderr=subprocess.STDOUT)
    try:
        assert p.wait(60) == 0, log.read_text()
    finally:
        stop_process(p)
    return json.loads(log.read_text().split("fuzz_clock: report ", 1)[1])


# the real-time flight is `realtime` (run alone at a higher priority by tests/run_suite.py): at load 20+ beside other
# flights quadlink's tick-rate watchdog ends it, spoofer or not (measured: both before and after the gate)
@pytest.mark.parametrize("lockstep", [pytest.param(False, marks=pytest.mark.realtime, id="realtime"),
                                      pytest.param(True, id="lockstep")])
def test_spoofed_clock_is_refused_and_the_flight_completes(tmp_path, procs, lockstep):
    # lockstep runs 0.6x (load 16) to ~25x real time: a 40 vehicle-s hold outlasts the spoofer's ~0.5 s at 25x
    fly, veh, gcs = start_pair(tmp_path, procs, veh_args=["--lockstep"] if lockstep else [],
                               fly_args=["--target", 0, 0, 2, "--hold", 40 if lockstep else 6, "--no-land",
                                         "--max-rtt-ms", "0"])
    fly.wait_for(r"step -> hold", 60.0)
    # 2**32 - 1 (49.7 days ahead) and 1.5 s (back, while the vehicle's own clock goes on: not a reboot); in real
    # time (1 s of it) each round also a STATUSTEXT with a terminal clear and a colour in it
    if lockstep:
        rep = spoof(tmp_path, fly.port, [2 ** 32 - 1, 1500], 30, 300)
    else:
        rep = spoof(tmp_path, fly.port, [2 ** 32 - 1, 1500], 60, 60, "--statustext", r"\x1b[2J\x1b[31mPWNED")
    rc = fly.wait(150.0)
    text = fly.text()
    assert rc == 0 and "hold -> done" in text, text[-3000:]
    link = fly.metrics()["link"]
    reasons = link["telemetry_rejected_reasons"]
    refused = sum(reasons.get(k, 0) for k in SPOOF_REASONS)
    print(f"spoofed clock ({'lockstep' if lockstep else 'real time'}): {rep['sent']} pairs sent, {reasons}, "
          f"{link['telemetry_rejected']} refused")
    # every spoofed ATTITUDE that reached quadlink is refused (UDP on loopback: the kernel may drop a few under load)
    assert refused >= 0.8 * rep["sent"], reasons
    assert link["handler_errors"] == 0
    # one counted log line a second at most, not one per packet
    lines = re.findall(r"telemetry refused: .*time_boot_ms", text)
    assert 1 <= len(lines) <= 4, lines
    assert "Traceback" not in text
    if lockstep:
        return
    # the spoofed STATUSTEXTs: shown escaped, never as control characters (before: ESC [ 2 J reached the log and
    # cleared the terminal); a burst of 20 then 5 a second, the rest counted (before: one log line per datagram)
    shown = re.findall(r"vehicle: .*PWNED.*", text)
    assert "\x1b" not in text and all(ln.startswith("vehicle: \\x1b[2J\\x1b[31mPWNED") for ln in shown), shown[:3]
    assert 20 <= len(shown) <= 30 and "more vehicle messages not shown" in text, len(shown)
