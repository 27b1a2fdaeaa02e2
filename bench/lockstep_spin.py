"""Spin-then-block waiting in the lockstep exchange, measured side by side with the blocking wait (issue 12).

In lockstep exactly one datagram is in flight: each process blocks in select() until the other's answer comes.
This bench flies bench/loopback.py's lockstep flight (px4, actuator, the 20 s [10, 10, 10] step) with both
processes waiting in one of three ways, alternating within one run:

  block        select() as in quadlink and sim_vehicle (the shipped code, unchanged)
  spin         adaptive spin-then-block on both sides: spin on a non-blocking poll() for up to 1 ms before the
               select(); more than 8 spins of a 128-wait window that miss or lose the CPU (a gap > 50 us in the
               loop's own clock readings) -> block for 256 waits (doubling up to 16384), then try a window again.
               While spinning each process is pinned (quadlink to the first allowed CPU, the vehicle to the
               second): unpinned, the kernel's sync wake-up puts the receiver on the sender's core, where the
               sender then spins on it
  spin-always  the same spin with a fixed 5 ms budget, never falling back (the best case for overlapping)

The spinning is injected by this bench only (quadlink's EventLoop._readable and the vehicle's poll_links are
wrapped; the vehicle is started through `python -c` with the wrapper), so no shipped code changes. Figures are
printed, never asserted:

    .venv/bin/python bench/lockstep_spin.py [--rounds 3] [--modes block,spin,spin-always]
"""
from __future__ import annotations

import argparse
import json
import os
import select
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

PREEMPTED_S = 50e-6        # a gap this long between two clock readings of the spin loop: we lost the CPU
WINDOW, WINDOW_BAD = 128, 8
BACKOFF_FIRST, BACKOFF_LAST = 256, 16384


class SpinWait:
    """Adaptive spin on file descriptors (see the module docstring); spin() -> True once one is readable."""

    def __init__(self, fds, budget_s: float = 1e-3, adaptive: bool = True, cpu_index: int = 0):
        self.budget_s, self.adaptive = budget_s, adaptive
        self._poll = select.poll()
        for f in fds:
            self._poll.register(f if isinstance(f, int) else f.fileno(), select.POLLIN)
        self._allowed = os.sched_getaffinity(0)
        cpus = sorted(self._allowed)
        self._cpu = cpus[cpu_index % len(cpus)] if len(cpus) >= 2 else None
        self.spinning, self._left, self._bad, self._backoff = False, 1, 0, BACKOFF_FIRST
        self.caught = self.missed = self.preempted = self.blocked = self.fallbacks = 0
        self.spin_s = 0.0

    def _pin(self, on: bool) -> None:
        if self._cpu is not None:
            os.sched_setaffinity(0, {self._cpu} if on else self._allowed)

    def spin(self) -> bool:
        if not self.spinning:
            self.blocked += 1
            self._left -= 1
            if self._left <= 0:
                self.spinning, self._left, self._bad = True, WINDOW, 0
                self._pin(True)
            return False
        poll, clock = self._poll.poll, time.perf_counter
        t0 = last = clock()
        end = t0 + self.budget_s
        ok = False
        while True:
            if poll(0):
                ok = True
                self.caught += 1
                break
            now = clock()
            if now - last > PREEMPTED_S:
                self.preempted += 1
                break
            last = now
            if now >= end:
                self.missed += 1
                break
        self.spin_s += clock() - t0
        if not self.adaptive:
            return ok
        if not ok:
            self._bad += 1
            if self._bad > WINDOW_BAD:              # this window failed: block for a while
                self.spinning, self._left = False, self._backoff
                self._backoff = min(BACKOFF_LAST, self._backoff * 2)
                self.fallbacks += 1
                self._pin(False)
                return False
        self._left -= 1
        if self._left <= 0:
            self._left, self._bad, self._backoff = WINDOW, 0, BACKOFF_FIRST
        return ok

    def stats(self) -> dict:
        return {"caught": self.caught, "missed": self.missed, "preempted": self.preempted, "blocked": self.blocked,
                "fallbacks": self.fallbacks, "spin_us_per_wait": round(self.spin_s * 1e6 / max(
                    1, self.caught + self.missed + self.preempted), 1)}


def _make(mode: str, fds, cpu_index: int) -> SpinWait | None:
    if mode == "block":
        return None
    return SpinWait(fds, 5e-3 if mode == "spin-always" else 1e-3, adaptive=mode == "spin", cpu_index=cpu_index)


def patch_vehicle(mode: str, stats_path: str) -> None:
    """In the vehicle process: spin before poll_links' select while lockstep is running (answers started, not
    free-running); the spin's figures go to stats_path at exit."""
    import atexit
    from sim_vehicle.vehicle import Vehicle
    orig = Vehicle.poll_links
    state: dict = {}

    def poll_links(self, timeout_s):
        ls = getattr(self.setpoint_gate, "__self__", None)
        if timeout_s > 0 and ls is not None and ls.started and not ls.free_running:
            sw = state.get("sw")
            if sw is None and all(ln.is_udp for ln in self.links):
                sw = state["sw"] = _make(mode, [s for ln in self.links for s in ln.wait_sockets()], 1)
            if sw is not None and sw.spin():
                timeout_s = 0.0
        return orig(self, timeout_s)

    Vehicle.poll_links = poll_links
    atexit.register(lambda: Path(stats_path).write_text(json.dumps(state["sw"].stats() if state.get("sw") else {})))


def patch_controller(mode: str, flight) -> None:
    """In this process: spin before the flight loop's select, on a lockstep vehicle only."""
    sw = None
    orig = flight._readable

    def readable(wait_s):
        nonlocal sw
        if flight.lockstep and not flight.wall_clocked and flight._select_fd is not None:
            if sw is None:
                sw = _make(mode, flight._select_fd, 0)
                flight._bench_spin = sw
            if sw is not None and sw.spin():
                return flight._select_fd
        return orig(wait_s)

    flight._readable = readable


def main(argv=None) -> int:
    import loopback
    from quadlink.cli import procs
    from quadlink.offboard import flight as flight_mod
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--modes", default="block,spin,spin-always")
    args = ap.parse_args(argv)
    modes = args.modes.split(",")
    print(f"lockstep spin bench: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; px4, actuator, "
          f"20 s step; modes {', '.join(modes)} alternating, {args.rounds} rounds")
    tmp = Path(tempfile.mkdtemp(prefix="lockstep_spin_"))
    orig_start, orig_init = loopback.start_vehicle, flight_mod.Flight.__init__
    results: dict = {m: [] for m in modes}
    for rnd in range(args.rounds):
        for mode in modes:
            stats_path = tmp / f"v_{rnd}_{mode}.json"

            def start_vehicle(autopilot, port, lockstep, rate_hz, _mode=mode, _sp=stats_path):
                code = (f"import sys; sys.path.insert(0, {str(HERE)!r}); import lockstep_spin; "
                        f"lockstep_spin.patch_vehicle({_mode!r}, {str(_sp)!r}); import runpy; "
                        f"sys.argv = ['sim_vehicle'] + sys.argv[1:]; runpy.run_module('sim_vehicle', "
                        f"run_name='__main__', alter_sys=True)")
                return procs.start([sys.executable, "-c", code, "--autopilot", autopilot, "--out",
                                    f"udpout:127.0.0.1:{port}", "--rate-hz", f"{rate_hz:g}", "--quiet", "--lockstep"])

            made: list = []

            def init(self, *a, _mode=mode, **k):
                orig_init(self, *a, **k)
                patch_controller(_mode, self)
                made.append(self)

            loopback.start_vehicle, flight_mod.Flight.__init__ = start_vehicle, init
            load = os.getloadavg()[0]
            cpu: dict = {}
            try:
                res = loopback.fly("px4", "actuator", True, 250.0, 20.0, cpu=cpu)
            finally:
                loopback.start_vehicle, flight_mod.Flight.__init__ = orig_start, orig_init
            sim_s = res.vehicle_between("step", "done") or res.vehicle_between("step", "hold")
            wall_s = res.wall_between("step", "done")
            n = max(res.stats["ticks"], 1)
            rt_us = wall_s / n * 1e6
            cc, vc = cpu.get("controller_s_per_tick", float("nan")), cpu.get("vehicle_s_per_tick", float("nan"))
            results[mode].append((sim_s / wall_s, rt_us, (cc + vc) * 1e6))
            time.sleep(0.2)
            vs = json.loads(stats_path.read_text()) if stats_path.exists() else {}
            cs = made[0]._bench_spin.stats() if made and getattr(made[0], "_bench_spin", None) else {}
            print(f"  round {rnd + 1} {mode:11s} load {load:4.2f}: {sim_s / wall_s:5.1f}x real time, {rt_us:4.0f} us "
                  f"per round trip, CPU per step controller {cc * 1e6:4.0f} + vehicle {vc * 1e6:4.0f} us"
                  + (f"\n      spin controller {cs}\n      spin vehicle    {vs}" if cs or vs else ""))
    print("summary (lockstep x, round trip us, CPU per step us: min / median / max over the rounds):")
    for mode, rows in results.items():
        cols = list(zip(*rows))
        med = [sorted(c)[len(c) // 2] for c in cols]
        print(f"  {mode:11s} x {min(cols[0]):.1f} / {med[0]:.1f} / {max(cols[0]):.1f}   round trip "
              f"{min(cols[1]):.0f} / {med[1]:.0f} / {max(cols[1]):.0f}   CPU {min(cols[2]):.0f} / {med[2]:.0f} / "
              f"{max(cols[2]):.0f}")
    print(f"OFFLINE real-time factor (same step, this run): {loopback.offline_rtf(2):.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
