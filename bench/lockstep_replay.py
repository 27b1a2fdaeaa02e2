"""The vehicle's CPU per lockstep step, measured without the controller: replay what a lockstep flight sent to
the vehicle into an in-process `sim_vehicle` over real UDP, and time each step in thread CPU time.

Why: on the shared 2-core machine the wall-clock lockstep figures (bench/loopback.py) move 2-4x with the load,
and even process CPU times move 1.5-2x (cache and core contention). A replay is deterministic (a lockstep flight
is a function of its inputs: the same datagrams give the same steps, checked: 0 stale answers), the CPU time of
this one thread is not charged for the time other processes run, and the minimum over repeats is stable to a
few percent, so two trees can be compared in one sitting (run this file from each, alternating).

1. Record: a lockstep flight of bench/loopback.py's kind (PX4 personality, actuator output, paper target
   10 10 10, 20 s hold, no landing) with the vehicle's .tlog, or --tlog FILE of any lockstep flight.
2. Replay each datagram the vehicle received (source system != its own), in order, to a fresh Vehicle with a
   Lockstep driver (not its wall-clock run loop: only `poll_links`), --repeats times.
3. Print the vehicle's CPU per step (min and median over repeats) and, with --split, the share of each part
   (wrapping the parts adds its own cost: the parts are printed with the wrapped total).

    .venv/bin/python bench/lockstep_replay.py [--tlog FILE] [--repeats 5] [--split]
"""
from __future__ import annotations

import argparse
import os
import socket
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink import autopilots, outputs  # noqa: E402
from quadlink.cli import procs  # noqa: E402
from quadlink.link import MavConnection  # noqa: E402
from quadlink.offboard.flight import Flight, FlyConfig  # noqa: E402
from sim_vehicle import cli as vcli  # noqa: E402
from sim_vehicle.lockstep import Lockstep  # noqa: E402


def record(tlog: Path, hold_s: float = 20.0) -> None:
    """A bench/loopback.py-style lockstep flight with the vehicle writing `tlog`."""
    conn = MavConnection("udpin:127.0.0.1:0", 245, 191)
    port = conn.local_address[1]
    cfg = FlyConfig(connect=f"udpin:127.0.0.1:{port}", output="actuator", autopilot="px4", rate_hz=250.0,
                    hold_s=0.0, min_step_s=hold_s, land=False, quiet=True,
                    set_params=outputs.thrust_setup_params("actuator", autopilots.by_name("px4")))
    f = Flight(cfg, conn=conn)
    f._own_conn = True
    veh = procs.start([sys.executable, "-m", "sim_vehicle", "--autopilot", "px4", "--lockstep", "--quiet",
                       "--out", f"udpout:127.0.0.1:{port}", "--tlog", str(tlog)])
    try:
        res = f.run()
    finally:
        procs.stop(veh, timeout_s=5.0)
    if res.code != 0:
        raise SystemExit(f"recording flight failed: {res.reason}")


def received_packets(tlog: Path, own_sysid: int = 1) -> list:
    """The packets of a vehicle .tlog that it received (source system not its own), in order."""
    b = tlog.read_bytes()
    out, i = [], 0
    while i + 8 < len(b):
        i += 8                                      # the big-endian time stamp
        n = (12 + b[i + 1] + (13 if b[i + 2] & 1 else 0)) if b[i] == 0xFD else (8 + b[i + 1])
        if b[i + 5] != own_sysid:
            out.append(b[i:i + n])
        i += n
    return out


PARTS = (  # (object path, attribute, label): the parts --split times
    ("ph", "step", "physics (1 kHz RK4 steps)"),
    ("v.fc", "tick", "flight control tick (mode logic, failsafes)"),
    ("ph", "set_rotor_command", "rotor command (mixer / inner loop)"),
    ("v.telemetry", "fields", "telemetry build (streams)"),
    ("ln", "send_args", "pack + batch (codecs; streams)"),
    ("v.telemetry", "frame_payloads", "frame build + pack (trees since 7e6dd99)"),
    ("ln", "send_payloads", "frame framing + batch (trees since 7e6dd99)"),
    ("ln", "end_batch", "sendto of the frame"),
    ("ln", "poll", "recvfrom + parse + decode"),
    ("v", "_apply_setpoint", "setpoint checks + decode + accept"),
)


def replay(packets: list, split: bool = False):
    """(vehicle CPU s per step, steps, stale answers, {part: CPU s per step})."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    args = vcli.build_parser().parse_args(["--autopilot", "px4", "--quiet", "--lockstep",
                                           "--out", f"udpout:127.0.0.1:{s.getsockname()[1]}"])
    v = vcli.Vehicle(vcli.make_config(args))
    lk = Lockstep(v)
    lk.send_frame()
    addr = v.links[0].local_address
    acc: dict = {}
    if split:
        objs = {"ph": v.physics, "v": v, "v.fc": v.fc, "v.telemetry": v.telemetry, "ln": v.links[0]}
        older = {"fields": "build", "send_args": "send"}      # the same parts in trees before 68c66c2
        for path, name, label in PARTS:
            obj = objs[path]
            if not hasattr(obj, name):
                if name not in older:
                    continue                                 # a part this tree does not have
                name = older[name]
            f = getattr(obj, name)

            def timed(*a, _f=f, _k=label, **k):
                t0 = time.thread_time()
                try:
                    return _f(*a, **k)
                finally:
                    acc[_k] = acc.get(_k, 0.0) + time.thread_time() - t0
            setattr(obj, name, timed)
    cpu = 0.0
    clock = time.thread_time
    try:
        for p in packets:
            s.sendto(p, addr)
            t0 = clock()
            v.poll_links(0.0)
            cpu += clock() - t0
            try:
                while True:
                    s.recv(4096)
            except BlockingIOError:
                pass
    finally:
        v.close()
        s.close()
    n = max(lk.steps, 1)
    return cpu / n, lk.steps, lk.stale, {k: t / n for k, t in acc.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tlog", type=Path, help="a lockstep flight's vehicle .tlog (default: record one)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--split", action="store_true", help="also time the parts (adds its own cost)")
    args = ap.parse_args(argv)
    tmp = None
    tlog = args.tlog
    if tlog is None:
        tmp = tempfile.TemporaryDirectory()
        tlog = Path(tmp.name) / "vehicle.tlog"
        record(tlog)
    pk = received_packets(tlog)
    print(f"lockstep replay: {len(pk)} datagrams to the vehicle from {tlog if args.tlog else 'a new recording'}, "
          f"load average {os.getloadavg()[0]:.2f}, tree {ROOT}")
    runs = [replay(pk) for _ in range(max(args.repeats, 1))]
    per = sorted(r[0] for r in runs)
    _, steps, stale, _ = runs[0]
    print(f"VEHICLE CPU per lockstep step: min {per[0] * 1e6:.1f} us, median {per[len(per) // 2] * 1e6:.1f} us "
          f"over {len(runs)} replays ({steps} steps, {stale} stale answers: 0 = the replay flew the recorded flight)")
    if args.split:
        best = min((replay(pk, True) for _ in range(3)), key=lambda r: r[0])
        print(f"  parts (timed: {best[0] * 1e6:.1f} us per step with the timers):")
        for k, t in sorted(best[3].items(), key=lambda kv: -kv[1]):
            print(f"    {k:44s} {t * 1e6:6.1f} us")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
