"""Timing figures that used to be asserted in tests (tests judge behaviour, this prints how fast it was).

    .venv/bin/python bench/timings.py

1. the link layer dropping 40 oversize (64 KiB) junk datagrams unparsed, against parsing 40 valid HEARTBEATs
   (tests/test_fuzz.py::test_oversize_datagrams_are_dropped_unparsed_and_cheap checks that they are dropped);
2. the fuzzer's sender pacing: 2000 datagrams at --rate 4000/s (the test checks only the lower bound);
3. sim-vehicle in real time: simulated seconds per wall second over 3 s, and the ATTITUDE rate in wall time
   (tests/test_vehicle_process.py::test_realtime_run_keeps_its_rate checks it never runs ahead, and 50 Hz in
   vehicle time).
Each figure is a ratio or rate measured in this run; nothing is asserted.
"""
from __future__ import annotations

import socket
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink.cli import procs  # noqa: E402
from quadlink.link import MavConnection, mavlink  # noqa: E402
from quadlink.link.connection import MAX_DATAGRAM_BYTES  # noqa: E402
from testkit.fuzz import Fuzzer, send  # noqa: E402


def _drain_s(rx: MavConnection, datagrams, expect: int) -> float:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        n0 = rx.stats.rx_datagrams
        for d in datagrams:
            s.sendto(d, rx.local_address)
        t0 = time.perf_counter()
        while rx.stats.rx_datagrams - n0 < expect and time.perf_counter() - t0 < 10:
            rx.poll(0.01)
        return time.perf_counter() - t0
    finally:
        s.close()


def oversize_cost() -> None:
    rx = MavConnection("udpin:127.0.0.1:0", 1, 1)
    try:
        fz = Fuzzer(10, kinds=["oversize_datagram"], role="vehicle")
        junk = [d.data for d in fz.datagrams(60) if len(d.data) > MAX_DATAGRAM_BYTES][:40]
        hb = rx.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(rx.mav)
        valid_s = _drain_s(rx, [hb] * len(junk), len(junk))
        junk_s = _drain_s(rx, junk, len(junk))
        print(f"oversize junk: {len(junk)} x 64 KiB dropped in {junk_s * 1e3:.2f} ms; {len(junk)} HEARTBEATs parsed "
              f"in {valid_s * 1e3:.2f} ms; junk/valid cost ratio {junk_s / max(valid_s, 1e-9):.2f} "
              f"(dropped: {rx.stats.rx_oversize})")
    finally:
        rx.close()


def sender_pacing() -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 23)
    sink.bind(("127.0.0.1", 0))
    try:
        rep = send(sink.getsockname(), Fuzzer(8, kinds=["random_bytes"]), 2000, rate_hz=4000)
        print(f"fuzz sender: 2000 datagrams at <= 4000/s took {rep.duration_s:.3f} s "
              f"(achieved {2000 / rep.duration_s:,.0f}/s = {2000 / rep.duration_s / 4000:.2f} of the asked rate)")
    finally:
        sink.close()


def realtime_ratio(seconds: float = 3.0) -> None:
    obs = MavConnection("udpin:127.0.0.1:0", 255, 190)
    p = procs.start([sys.executable, "-m", "sim_vehicle", "--quiet", "--out",
                     f"udpout:127.0.0.1:{obs.local_address[1]}"])
    try:
        first = obs.wait_message("ATTITUDE", 20)
        if first is None:
            print("sim-vehicle real time: no ATTITUDE within 20 s")
            return
        w0, last, n = time.monotonic(), first, 0
        while time.monotonic() - w0 < seconds:
            for m in obs.poll(0.1):
                if m.get_type() == "ATTITUDE":
                    last, n = m, n + 1
        wall = time.monotonic() - w0
        sim_s = (last.time_boot_ms - first.time_boot_ms) / 1000.0
        print(f"sim-vehicle real time: {sim_s:.3f} s simulated in {wall:.3f} s wall = {sim_s / wall:.3f}; "
              f"ATTITUDE {n / wall:.1f}/s wall, {n / max(sim_s, 1e-9):.1f}/s vehicle time")
    finally:
        procs.stop(p, timeout_s=5.0)
        obs.close()


if __name__ == "__main__":
    oversize_cost()
    sender_pacing()
    realtime_ratio()
