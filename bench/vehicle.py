"""sim_vehicle performance: CPU share of one core in real time (1 kHz physics, 250 Hz SMC, default telemetry on
the two default-style links, hovering), the fastest free-running speed-up (--speedup 0), and a per-part cost
breakdown in-process. Prints figures; asserts nothing.

    .venv/bin/python bench/vehicle.py [--seconds 10]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from conftest import free_udp_port, start_process, stop_process  # noqa: E402
from quadlink.link import MavConnection, mavlink as ml  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / TICK


def start_hovering(extra):
    p_api, p_gcs = free_udp_port(), free_udp_port()
    api = MavConnection(f"udpin:127.0.0.1:{p_api}", 255, 190)
    gcs = MavConnection(f"udpin:127.0.0.1:{p_gcs}", 255, 191)
    p = start_process([sys.executable, "-m", "sim_vehicle", "--quiet", "--out", f"udpout:127.0.0.1:{p_api}",
                       "--out", f"udpout:127.0.0.1:{p_gcs}"] + extra)
    assert api.wait_message("HEARTBEAT", 20), "no heartbeat"
    gcs.wait_message("HEARTBEAT", 5)
    api.send(api.mav.command_long_encode(1, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    api.send(api.mav.command_long_encode(1, 1, ml.MAV_CMD_NAV_TAKEOFF, 0, *[float("nan")] * 7))
    return p, api, gcs


def drain(conns, seconds):
    n, last = 0, None
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        for c in conns:
            for m in c.poll(0.01):
                n += 1
                if m.get_type() == "ATTITUDE":
                    last = m.time_boot_ms
    return n, last


def realtime_cpu(seconds: float):
    p, api, gcs = start_hovering([])
    try:
        drain((api, gcs), 4.0)                       # take off and settle
        c0, w0 = cpu_s(p.pid), time.monotonic()
        n, _ = drain((api, gcs), seconds)
        c1, w1 = cpu_s(p.pid), time.monotonic()
        return 100.0 * (c1 - c0) / (w1 - w0), n / (w1 - w0)
    finally:
        stop_process(p)
        api.close()
        gcs.close()


def free_running_speedup(seconds: float):
    p, api, gcs = start_hovering(["--speedup", "0"])
    try:
        _, t0 = drain((api, gcs), 1.0)
        w0 = time.monotonic()
        _, t1 = drain((api, gcs), seconds)
        return (t1 - t0) / 1000.0 / (time.monotonic() - w0)
    finally:
        stop_process(p)
        api.close()
        gcs.close()


def breakdown(sim_s: float = 10.0):
    from sim_vehicle.vehicle import Config, Vehicle
    port = free_udp_port()
    sink = MavConnection(f"udpin:127.0.0.1:{port}")
    v = Vehicle(Config(outs=(f"udpout:127.0.0.1:{port}",), quiet=True))
    try:
        v.fc.arm(0)
        v.fc.takeoff_alt = 2.0
        v.fc.set_mode("TAKEOFF")
        for _ in range(int(3e6 / v.period_us)):
            v.advance_period()
        n = int(sim_s * 1e6 / v.period_us)
        ph = v.physics
        x0, w0 = list(ph.x), list(ph.w)
        t0 = time.perf_counter()
        for _ in range(n):                 # control ticks on the hovering state (state held)
            ph.set_rotor_command(v.fc.tick(v.t_us))
        t_ctl = (time.perf_counter() - t0) / n
        ph.x, ph.w = x0, w0
        t0 = time.perf_counter()
        for _ in range(n * v.period_steps):
            ph.step()
        t_phys = (time.perf_counter() - t0) / (n * v.period_steps)
        t0 = time.perf_counter()
        for _ in range(n):                 # what the default streams cost to build, pack and send
            v.t_us += v.period_us
            v.send_due()
        t_tel = (time.perf_counter() - t0) / n
        sink.poll(0)
        return t_phys, t_ctl, t_tel, v.period_us
    finally:
        v.close()
        sink.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}")
    t_phys, t_ctl, t_tel, period_us = breakdown()
    per_s = 1e6 / period_us
    print(f"in-process: physics step {t_phys * 1e6:.1f} us (x1000/s = {t_phys * 1e3 * 100:.1f} % core), "
          f"SMC+mixer tick {t_ctl * 1e6:.1f} us (x{per_s:.0f}/s = {t_ctl * per_s * 100:.1f} %), "
          f"telemetry per tick (default rates, 1 link) {t_tel * 1e6:.1f} us (= {t_tel * per_s * 100:.1f} %)")
    cpu, msg_rate = realtime_cpu(a.seconds)
    print(f"real time, hovering, 2 links, default telemetry: {cpu:.1f} % of one core "
          f"(target < 25 %), {msg_rate:.0f} msg/s received by the two clients")
    sp = free_running_speedup(a.seconds / 2)
    print(f"free-running (--speedup 0), hovering, 2 links: {sp:.1f}x real time")


if __name__ == "__main__":
    main()
