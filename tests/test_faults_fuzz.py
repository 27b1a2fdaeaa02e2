"""Hostile datagrams during a real flight (two real processes on 127.0.0.1, two fuzzers at 1,000 datagrams/s
below the flight's priority): unsigned and signed. Nothing crashes, the flight converges, every refusal is
counted, kernel drops are measured.

The process helpers (VehicleProc, FlyProc, Gcs, start_pair, the procs fixture) are in faultkit.py; the other faults
(kill -9, restart, impaired link, lost ACKs) are tests/test_faults.py.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import threading
import time

import pytest

from conftest import PYTHON, start_process, stop_process
from faultkit import (PX4_OFFBOARD, SUMMARY_RE, FlyProc, Gcs, VehicleProc, ned_target, procs,  # noqa: F401 (fixture)
                      start_pair, wait_text)


# ---------------------------------------------------------------------- hostile input during a flight
FUZZ_COUNT = int(os.environ.get("QUADLINK_FUZZ_COUNT", "5000"))
# 1000 datagrams/s at each endpoint (4 per control tick; bench/fuzz_full.py floods at 4000/s): at 2500/s the two Python
# fuzzers, the vehicle and quadlink filled ~1.3 of this 2-core machine's cores, and beside three busy loops at the
# same priority (no nice -10 for the real-time part: a machine without CAP_SYS_NICE) starved quadlink to 96-118 of
# its 250 ticks/s, so its tick-rate watchdog (rightly) landed the vehicle: 3 of 3 runs failed; at 1000/s 3 of 3 passed
# (session 12, docs/testing.md). QUADLINK_FUZZ_RATE sets another rate.
FUZZ_RATE = int(os.environ.get("QUADLINK_FUZZ_RATE", "1000"))
# The flights under fuzz hold this long, so that both fuzzers (started at 'arm -> offboard', 5 s of sending plus
# a process start that a loaded machine stretches to seconds) finish while the receivers are still there: with a
# 2 s hold, quadlink had exited after reading 1412 of 5000 datagrams (no kernel drop: nobody was listening any
# more) and the vehicle, out of OFFBOARD, ignored instead of rejecting late bad setpoints -- at load 6 and above.
FUZZ_HOLD_S = 8
# The fuzzers are background adversaries: they run FUZZ_NICE below the flight (their process and autogroup), stop
# sending FUZZ_HOLD_S after 'arm -> offboard' (the receivers live the step plus the hold), and must have sent at
# least FUZZ_MIN by then. At the flight's priority, two suites side by side on 2 cores (load 12-18) starved quadlink
# to 5-86 of 250 ticks/s and its watchdog landed the vehicle; lowered without a deadline they took 14.4 s for 5000
# datagrams, past the hold (sessions 12-13, docs/testing.md "Background fuzzers").
FUZZ_NICE = 10
FUZZ_MIN = FUZZ_COUNT // 10


def fuzz_proc(tmp, name, port, stop_at_epoch_s, *args):
    f = open(tmp / f"{name}.log", "wb")
    p = start_process([PYTHON, "-m", "testkit.fuzz", "--target", "udp", f"127.0.0.1:{port}",
                       "--count", str(FUZZ_COUNT), "--rate", str(FUZZ_RATE), "--nice", str(FUZZ_NICE),
                       "--stop-at-epoch-s", f"{stop_at_epoch_s:.3f}", *args],
                      stdout=f, stderr=subprocess.STDOUT)
    f.close()
    return p


def udp_drops(port: int) -> int:
    """Datagrams the kernel dropped at the UDP socket bound to 127.0.0.1:port because its owner did not read in
    time (Linux /proc/net/udp, last column; 0 where that is not available)."""
    try:
        with open("/proc/net/udp") as f:
            rows = f.read().splitlines()[1:]
    except OSError:
        return 0
    for row in rows:
        cols = row.split()
        if len(cols) >= 13 and cols[1].rsplit(":", 1)[-1] == f"{port:04X}":
            return int(cols[-1])
    return 0


class DropWatch:
    """Samples udp_drops of some ports in a thread until stopped (the socket disappears when its process exits,
    so the largest value seen is kept). On a loaded machine a 2500/s flood overflows a busy receiver's buffer:
    what the kernel drops never reached the program, so it is neither accepted nor refused by it."""

    def __init__(self, *ports):
        self.ports, self.max = ports, {p: 0 for p in ports}
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        while not self._stop.wait(0.1):
            for p in self.ports:
                self.max[p] = max(self.max[p], udp_drops(p))

    def stop(self) -> dict:
        self._stop.set()
        self._t.join(2.0)
        return self.max


def fuzz_report(tmp, name) -> dict:
    text = (tmp / f"{name}.log").read_text()
    return json.loads(text.split("fuzz: report ", 1)[1])


def fuzz_flight(tmp, fly, veh_port: int, fly_port: int, v_args, c_args):
    """Both fuzzers during the flight: fuzz_vehicle at the vehicle's offboard-link port, fuzz_fly at quadlink's,
    kernel drops sampled meanwhile. Returns (fly's exit code, (drops vehicle, drops quadlink), (report vehicle,
    report quadlink)); both fuzzers must have sent everything, or at least FUZZ_MIN by their deadline."""
    stop_at = time.time() + FUZZ_HOLD_S
    fz_v = fuzz_proc(tmp, "fuzz_vehicle", veh_port, stop_at, "--role", "vehicle", *v_args)
    fz_c = fuzz_proc(tmp, "fuzz_fly", fly_port, stop_at, "--role", "controller", *c_args)
    drops = DropWatch(veh_port, fly_port)
    try:
        rc = fly.wait(60.0)
        assert fz_v.wait(60) == 0 and fz_c.wait(60) == 0
    finally:
        stop_process(fz_v)
        stop_process(fz_c)
        dropped = drops.stop()
    reports = (fuzz_report(tmp, "fuzz_vehicle"), fuzz_report(tmp, "fuzz_fly"))
    for rep in reports:
        assert rep["sent"] == FUZZ_COUNT or (rep["deadline_reached"] and rep["sent"] >= FUZZ_MIN), rep
    return rc, (dropped[veh_port], dropped[fly_port]), reports


@pytest.mark.realtime
def test_fuzz_both_endpoints_during_a_flight(tmp_path, procs):
    """CI-sized fuzz: FUZZ_COUNT hostile datagrams at each endpoint while the vehicle flies to its target."""
    target = (2.0, -2.0, 3.0)
    # --max-rtt-ms 0 (guard off): this test is about input handling. Under this flood the TIMESYNC round trip is
    # a measure of how busy the machine is (~180 ms on a quiet 2-core box, 460 ms with a second suite beside it),
    # and the guard would then (correctly) land the vehicle; the guard has its own test
    # (test_link_too_slow_mid_flight_fails_safe, below), so here it is off rather than at a guessed margin.
    fly, veh, gcs = start_pair(tmp_path, procs, fly_args=["--target", *target, "--hold", FUZZ_HOLD_S, "--no-land",
                                                          "--max-rtt-ms", "0"])
    fly.wait_for(r"arm -> offboard", 30.0)
    fly_port = int(re.search(r"udpin:127\.0\.0\.1:(\d+)", fly.text()).group(1))
    rc, (drop_v, drop_c), (rep_v, rep_c) = fuzz_flight(
        tmp_path, fly, veh.local_ports[0], fly_port,
        ("--seed", "11", "--controller", "245:191", "--takeover", "--spoof-controller"), ("--seed", "12"))
    text = fly.text()
    assert rc == 0 and "step -> hold" in text and "hold -> done" in text, text[-3000:]
    veh.stop()
    s = veh.summary()
    link = fly.metrics()["link"]
    print(f"fuzz during flight: vehicle {rep_v['sent']} sent in {rep_v['duration_s']:.1f} s -> {s}; "
          f"fly {rep_c['sent']} sent -> rx_bad {link['rx_bad']} of {link['rx_datagrams']} datagrams, telemetry "
          f"rejected {link['telemetry_rejected']} {link['telemetry_rejected_reasons']}, handler errors "
          f"{link['handler_errors']}")
    assert s["handler_errors"] == 0
    framing_v = rep_v["by_expect"].get("parse", 0)
    assert s["rx_bad"] >= framing_v - drop_v, (s, rep_v["by_expect"], drop_v)
    assert s["setpoints_rejected"] >= 0.3 * rep_v["by_kind"]["bad_setpoint"], (s, rep_v["by_kind"])
    assert s["ignored"] >= 0.5 * (rep_v["by_kind"]["other_target"] + rep_v["by_kind"]["takeover"]), s
    assert link["rx_bad"] >= rep_c["by_expect"].get("parse", 0) - drop_c, (link, drop_c)
    assert link["telemetry_rejected"] >= 0.2 * rep_c["by_kind"]["bad_telemetry"], link
    assert link["handler_errors"] == 0
    assert "Traceback" not in veh.text() and "Traceback" not in text


@pytest.mark.realtime
def test_fuzz_signed_flight_lets_no_one_in(tmp_path, procs):
    """Both sides sign (--require-signing on quadlink): unsigned, wrongly keyed and stale signed copies of
    *harmful* content (force disarm, land, mode changes, 60-degree setpoints, spoofed telemetry) at both
    endpoints during a flight are all refused and counted; the flight completes."""
    key = "5a" * 32
    fly, veh, gcs = start_pair(tmp_path, procs, veh_args=["--signing-key", key],
                               fly_args=["--target", 1, 1, 2, "--hold", FUZZ_HOLD_S, "--no-land", "--signing-key", key,
                                         "--require-signing", "--max-rtt-ms", "400"])
    fly.wait_for(r"arm -> offboard", 30.0)
    cats = "unsigned_valid,wrong_key,stale_signed,bad_setpoint,random_magic"
    rc, (drop_v, drop_c), (rep_v, rep_c) = fuzz_flight(
        tmp_path, fly, veh.local_ports[0], fly.port,
        ("--seed", "21", "--controller", "245:191", "--categories", cats, "--signing-key", key),
        ("--seed", "22", "--categories", "unsigned_valid,wrong_key,stale_signed,bad_telemetry", "--signing-key", key))
    assert rc == 0 and "step -> hold" in fly.text(), fly.text()[-3000:]
    veh.stop()
    s = veh.summary()
    link = fly.metrics()["link"]
    # every well-formed frame the fuzzers sent lacks a valid signature (bad_setpoint/bad_telemetry unsigned too)
    well_formed_v = rep_v["sent"] - rep_v["by_kind"].get("random_magic", 0)
    print(f"signed fuzz: vehicle refused {s['signature']} of {well_formed_v} well-formed datagrams, "
          f"setpoints rejected {s['setpoints_rejected']}; fly refused {link['rx_sig_rejected']} of "
          f"{rep_c['sent']}, telemetry refused {link['telemetry_rejected']}")
    # Each side counts what reached its socket: on a loaded machine the kernel drops part of the flood before the
    # receiver reads it (three suites on 2 cores: quadlink saw 2549 of 5000, refusing every one). DropWatch counts
    # those drops at the socket; every datagram that did arrive must have been refused.
    assert s["signature"] >= 0.99 * (well_formed_v - drop_v), (s, rep_v["by_kind"], drop_v)
    assert s["setpoints_rejected"] == 0          # nothing unsigned even reached validation
    assert link["rx_sig_rejected"] >= 0.99 * (rep_c["sent"] - drop_c), (link, drop_c)
    assert link["telemetry_rejected"] == 0 and s["handler_errors"] == 0 and link["handler_errors"] == 0
