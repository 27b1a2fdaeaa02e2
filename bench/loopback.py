"""Loopback benchmark of `quadlink fly` against the bundled vehicle over real UDP (two processes).

1. Lockstep: wall time of the demo's 20 s step (paper [10, 10, 10], actuator output unless --output) as a
   real-time factor = 20 s / wall seconds between entering `step` and leaving `hold` (target >= 50x).
2. Real time at 250 Hz (vehicle at speed-up 1): latency from a telemetry datagram's receipt (the one that
   completes a sample) to the setpoint's send, and loop jitter = |interval between setpoint sends - 4 ms|;
   p50 / p99 (target p99 < 1 ms).
Figures are printed, never asserted. Both processes wait for each other's datagram in select(); the same flight
with spinning waits instead, side by side, is bench/lockstep_spin.py (measured, not kept: docs/flying-real-vehicles.md
"Fourth pass").

Each lockstep run is flown twice, alternating: with the scheduler's placement, and with the pair (this process, the
controller, and the vehicle it starts) on one CPU (`--pair-cpu`, os.sched_setaffinity; what `taskset -c N` does).
A serial lockstep pair gains nothing from two cores, and on an otherwise idle machine the scheduler wakes each
process on the idle core: a cross-core wake-up per datagram (docs/flying-real-vehicles.md, "Sixth pass").

    .venv/bin/python bench/loopback.py [--output actuator|attitude|rates] [--autopilot px4|ardupilot]
                                       [--realtime-s 10] [--skip-realtime] [--pair-cpu N|none]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink import autopilots, outputs  # noqa: E402
from quadlink.offboard.flight import Flight, FlyConfig  # noqa: E402
from quadlink.link import MavConnection  # noqa: E402
from quadlink.cli import procs  # noqa: E402


def start_vehicle(autopilot, port, lockstep, rate_hz):
    argv = [sys.executable, "-m", "sim_vehicle", "--autopilot", autopilot, "--out", f"udpout:127.0.0.1:{port}",
            "--rate-hz", f"{rate_hz:g}", "--quiet"]
    if lockstep:
        argv.append("--lockstep")
    return procs.start(argv)


def stop(p):
    procs.stop(p, timeout_s=5.0)


def proc_cpu_s(pid) -> float:
    """utime + stime of a process [s] (Linux /proc)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def fly(autopilot, output, lockstep, rate_hz, record_s, hook=None, cpu=None):
    conn = MavConnection("udpin:127.0.0.1:0", 245, 191)       # port 0: a free port, no race
    port = conn.local_address[1]
    # what makes SET_ATTITUDE_TARGET.thrust mean thrust on this autopilot (ArduPilot: GUID_OPTIONS bit 3)
    params = outputs.thrust_setup_params(output, autopilots.by_name(autopilot))
    cfg = FlyConfig(connect=f"udpin:127.0.0.1:{port}", output=output, autopilot=autopilot, rate_hz=rate_hz,
                    hold_s=0.0, min_step_s=record_s, land=False, set_params=params, quiet=True)
    f = Flight(cfg, conn=conn)
    f._own_conn = True
    veh = start_vehicle(autopilot, port, lockstep, rate_hz)
    marks = {}

    def _hook(rx, tx):
        if "t0" not in marks and f.phase == "step":
            marks["t0"] = (time.process_time(), proc_cpu_s(veh.pid), os.times())
            marks["n"] = 0
        elif "t0" in marks:
            # CPU up to (about) the last control tick, not the flight's end-of-run work: read every 256th tick
            # (the clocks are system calls; reading them every tick added its own cost to the figure)
            n = marks["n"] = marks["n"] + 1
            if n % 256 == 0:
                marks["c1"] = (time.process_time(), os.times(), n)
                marks["v1"] = (proc_cpu_s(veh.pid), n)
        if hook is not None:
            hook(rx, tx)

    f.tick_hook = _hook
    try:
        res = f.run()
        if cpu is not None and "v1" in marks:
            c0, v0, t0 = marks["t0"]
            c1, t1, n = marks["c1"]
            v1, nv = marks["v1"]
            cpu["controller_s_per_tick"] = (c1 - c0) / n
            cpu["controller_sys_s_per_tick"] = (t1.system - t0.system) / n
            cpu["vehicle_s_per_tick"] = (v1 - v0) / nv
    finally:
        stop(veh)
    if res.code != 0:
        raise SystemExit(f"flight failed: {res.reason}")
    return res


def calibration_us() -> float:
    """pymavlink parse of one ATTITUDE datagram on this machine right now [us]. Reference §7.2 measured
    5.9-6.5 us on this VM type when idle; the ratio scales every figure below (shared CI machines are busy)."""
    from quadlink.link import mavlink
    m = mavlink.MAVLink(None, 1, 1)
    b = bytes(m.attitude_encode(1234, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03).pack(m))
    par = mavlink.MAVLink(None, 245, 191)
    par.robust_parsing = True
    n = 3000
    t = time.perf_counter()
    for _ in range(n):
        par.parse_buffer(b)
    return (time.perf_counter() - t) / n * 1e6


def offline_rtf(runs: int) -> float:
    """Best real-time factor of the offline closed loop on the same 20 s step, measured in this run."""
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.sim.closedloop import simulate
    af, g = load_airframe(), load_gains()
    best = float("inf")
    for _ in range(max(runs, 1)):
        t0 = time.perf_counter()
        simulate(af, g, (10.0, 10.0, 10.0), 20.0)
        best = min(best, time.perf_counter() - t0)
    return 20.0 / best


def pct(a, q):
    return float(np.percentile(np.asarray(a), q)) if len(a) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default="actuator", choices=("attitude", "rates", "actuator"))
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    ap.add_argument("--rate-hz", type=float, default=250.0)
    ap.add_argument("--runs", type=int, default=3, help="lockstep runs (best and median printed)")
    ap.add_argument("--realtime-s", type=float, default=10.0, help="real-time flight length (vehicle s)")
    ap.add_argument("--skip-realtime", action="store_true")
    ap.add_argument("--pair-cpu", default="0", metavar="N|none",
                    help="also fly each lockstep run with controller and vehicle on CPU N (default 0; none: only the "
                         "scheduler's placement)")
    args = ap.parse_args(argv)
    allowed = os.sched_getaffinity(0)
    pair_cpu = None if args.pair_cpu == "none" else int(args.pair_cpu)
    if pair_cpu is not None and pair_cpu not in allowed:
        raise SystemExit(f"bench/loopback.py: --pair-cpu {pair_cpu}: not one of this process's CPUs {sorted(allowed)}")
    print(f"loopback bench: {args.autopilot} personality, {args.output} output, {args.rate_hz:g} Hz, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    cal = calibration_us()
    print(f"machine speed now: one ATTITUDE parse = {cal:.1f} us (reference §7.2, idle: ~6 us -> this run is "
          f"~{cal / 6.2:.1f}x slower than an idle machine)")

    # 1. lockstep real-time factor of the 20 s step, each run with the scheduler's placement and with the pair on one CPU
    modes = [("scheduler", None)] + ([("one CPU", pair_cpu)] if pair_cpu is not None else [])
    rtfs = {name: [] for name, _ in modes}
    lat_all = []
    for i in range(args.runs):
        for name, cpu_n in modes:
            lat = []
            cpu = {}
            os.sched_setaffinity(0, {cpu_n} if cpu_n is not None else allowed)   # the vehicle inherits it
            try:
                res = fly(args.autopilot, args.output, True, args.rate_hz, 20.0,
                          hook=lambda rx, tx: lat.append(tx - rx), cpu=cpu)
            finally:
                os.sched_setaffinity(0, allowed)
            sim_s = res.vehicle_between("step", "done") or res.vehicle_between("step", "hold")
            wall_s = res.wall_between("step", "done")
            rtfs[name].append(sim_s / wall_s)
            if cpu_n is None:
                lat_all.extend(lat)
            print(f"  lockstep run {i + 1} ({name}): {sim_s:.2f} s of vehicle time in {wall_s:.3f} s wall = "
                  f"{sim_s / wall_s:.1f}x real time ({res.stats['ticks']} ticks, "
                  f"{wall_s / max(res.stats['ticks'], 1) * 1e6:.0f} us per lockstep round trip), load "
                  f"{os.getloadavg()[0]:.2f}")
            if cpu:
                n = max(res.stats["ticks"], 1)
                cc, vc = cpu["controller_s_per_tick"], cpu["vehicle_s_per_tick"]
                print(f"    CPU per step: controller {cc * 1e6:.0f} us (of which kernel "
                      f"{cpu['controller_sys_s_per_tick'] * 1e6:.0f} us), vehicle {vc * 1e6:.0f} us -> "
                      f"CPU-only bound on this machine now (serial lockstep): {20.0 / ((cc + vc) * n):.1f}x")
    for name, _ in modes:
        r = rtfs[name]
        print(f"LOCKSTEP real-time factor (20 s step, {name}): best {max(r):.1f}x, median "
              f"{float(np.median(r)):.1f}x (target >= 20x)")
    off = offline_rtf(args.runs)
    print(f"OFFLINE real-time factor (same 20 s step, quadlink.sim.closedloop.simulate, this run): best {off:.1f}x")
    for name, _ in modes:
        r = rtfs[name]
        print(f"lockstep/offline real-time ratio ({name}): {max(r) / off:.2f} (best against best; median "
              f"{float(np.median(r)) / off:.2f}) (issue 12 target: >= 0.6)")
    print(f"  controller share per step (telemetry receipt -> setpoint send): p50 {pct(lat_all, 50) * 1e6:.0f} us, "
          f"p99 {pct(lat_all, 99) * 1e6:.0f} us")

    # 2. real time at rate_hz: latency and jitter
    if not args.skip_realtime:
        rx_l, tx_l = [], []
        res = fly(args.autopilot, args.output, False, args.rate_hz, args.realtime_s,
                  hook=lambda rx, tx: (rx_l.append(rx), tx_l.append(tx)))
        t0 = res.t_step_s
        log = res.log
        keep = log[:, 0] >= t0               # the step + hold (steady streaming), not the setup
        rx = np.asarray(rx_l)[-int(keep.sum()):]
        tx = np.asarray(tx_l)[-int(keep.sum()):]
        lat = (tx - rx) * 1e6
        period = 1e6 / args.rate_hz
        jit = np.abs(np.diff(tx) * 1e6 - period)
        print(f"REALTIME {args.rate_hz:g} Hz, {len(tx)} ticks over {res.vehicle_between('step', 'done'):.1f} s:")
        print(f"  latency telemetry receipt -> setpoint send: p50 {pct(lat, 50):.0f} us, p99 {pct(lat, 99):.0f} us, "
              f"max {lat.max():.0f} us")
        print(f"  loop jitter |send interval - {period:.0f} us|: p50 {pct(jit, 50):.0f} us, p99 {pct(jit, 99):.0f} us "
              f"(target p99 < 1000 us); missed ticks (interval > 1.5 periods): "
              f"{int(np.count_nonzero(np.diff(tx) * 1e6 > 1.5 * period))}")
        jrx = np.abs(np.diff(rx) * 1e6 - period)
        print(f"  of which the vehicle + network: |telemetry arrival interval - {period:.0f} us|: p50 "
              f"{pct(jrx, 50):.0f} us, p99 {pct(jrx, 99):.0f} us (the loop is telemetry-driven: a setpoint "
              f"goes out when its sample arrives)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
