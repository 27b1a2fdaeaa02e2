"""Both sides' CPU per lockstep step, measured in thread CPU time: bench/loopback.py's lockstep flight with the
vehicle (sim_vehicle.Vehicle + its Lockstep driver) in a thread of this process instead of a second process.

Why: bench/loopback.py's wall and process-CPU figures move 2-4x with the machine's load (six engineers on two
cores); a thread's CPU time (time.thread_time) is not charged for other processes, and the lockstep protocol
makes the flight the same flight every time (one setpoint per frame), so the per-step CPU of each side is
comparable between two source trees run one after the other. The two threads alternate on the GIL as the two
processes alternate on a core (each blocks in select while the other works); what this cannot show is the
processes' wake-up and cache costs (bench/loopback.py does, on a quiet machine).

Prints, per run: steps, controller (quadlink) and vehicle thread CPU per step over the step + hold phases;
then min and median over the runs.

    cd TREE && .venv/bin/python bench/lockstep_threads.py [--runs 5] [--output actuator|attitude|rates]
                                                           [--autopilot px4|ardupilot]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink import autopilots, outputs  # noqa: E402
from quadlink.link import MavConnection  # noqa: E402
from quadlink.offboard.flight import Flight, FlyConfig  # noqa: E402
from sim_vehicle import cli as vcli  # noqa: E402
from sim_vehicle.lockstep import Lockstep  # noqa: E402


def fly_once(autopilot: str, output: str, step_s: float = 20.0) -> tuple:
    """(steps, controller s per step, vehicle s per step) of one lockstep flight, in thread CPU time."""
    conn = MavConnection("udpin:127.0.0.1:0", 245, 191)
    port = conn.local_address[1]
    cfg = FlyConfig(connect=f"udpin:127.0.0.1:{port}", output=output, autopilot=autopilot, rate_hz=250.0,
                    hold_s=0.0, min_step_s=step_s, land=False, quiet=True,
                    set_params=outputs.thrust_setup_params(output, autopilots.by_name(autopilot)))
    f = Flight(cfg, conn=conn)
    f._own_conn = True
    args = vcli.build_parser().parse_args(["--autopilot", autopilot, "--quiet", "--lockstep",
                                           "--out", f"udpout:127.0.0.1:{port}"])
    v = vcli.Vehicle(vcli.make_config(args))
    lk = Lockstep(v)
    marks: dict = {}
    vcpu = [0.0, 0]                  # the vehicle thread's CPU time and steps, sampled by its own thread

    step = lk._on_setpoint

    def timed_step():                # runs in the vehicle's thread: read its clock there
        step()
        vcpu[0], vcpu[1] = time.thread_time(), lk.steps
        if "v0" not in marks and marks.get("armed_step"):
            marks["v0"] = (vcpu[0], lk.steps)
    v.on_setpoint_message = timed_step

    def hook(rx, tx):
        if f.phase == "step" and "c0" not in marks:
            marks["c0"] = (time.thread_time(), f.n_ticks)
            marks["armed_step"] = True
        elif "c0" in marks:
            marks["c1"] = (time.thread_time(), f.n_ticks)
            marks["v1"] = (vcpu[0], vcpu[1])
    f.tick_hook = hook
    t = threading.Thread(target=lk.run, daemon=True)
    t.start()
    try:
        res = f.run()
    finally:
        v.stop_requested = True
        t.join(5)
        v.close()
    if res.code != 0:
        raise SystemExit(f"flight failed: {res.reason}")
    (c0, n0), (c1, n1) = marks["c0"], marks["c1"]
    (v0, s0), (v1, s1) = marks["v0"], marks["v1"]
    return n1 - n0, (c1 - c0) / max(n1 - n0, 1), (v1 - v0) / max(s1 - s0, 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--output", default="actuator", choices=("attitude", "rates", "actuator"))
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    args = ap.parse_args(argv)
    print(f"lockstep threads: {args.autopilot} {args.output}, tree {ROOT}, load average {os.getloadavg()[0]:.2f}")
    cs, vs = [], []
    for i in range(max(args.runs, 1)):
        n, c, v = fly_once(args.autopilot, args.output)
        cs.append(c)
        vs.append(v)
        print(f"  run {i + 1}: {n} steps, CPU per step: controller {c * 1e6:.1f} us, vehicle {v * 1e6:.1f} us, "
              f"sum {(c + v) * 1e6:.1f} us", flush=True)
    print(f"LOCKSTEP CPU per step (thread time, min / median of {len(cs)}): controller {min(cs) * 1e6:.1f} / "
          f"{statistics.median(cs) * 1e6:.1f} us, vehicle {min(vs) * 1e6:.1f} / {statistics.median(vs) * 1e6:.1f} us, "
          f"sum {min(c + v for c, v in zip(cs, vs)) * 1e6:.1f} / "
          f"{statistics.median(c + v for c, v in zip(cs, vs)) * 1e6:.1f} us; load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
