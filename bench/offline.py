"""Offline closed loop speed: wall seconds per simulated second and the real-time factor, pure Python.

    python bench/offline.py [--duration S] [--repeat K] [--rate-hz HZ] [--physics-hz HZ]

Runs quadlink.sim.closedloop.simulate (corrected model with RK4 at --physics-hz, default 1 kHz; SMC cascade + mixer
at --rate-hz, default 250 Hz; logging every tick) on the paper's [10, 10, 10] step, best of K runs, and
prints the figures with a per-part breakdown (physics / controller / mixer per tick). Issue 2's target is
>= 50x real time; this prints the figure and never asserts it (machines differ).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadlink.control import make_controller  # noqa: E402
from quadlink.control.protocol import Reference  # noqa: E402
from quadlink.core.state import VehicleState  # noqa: E402
from quadlink.core.mixer import mix  # noqa: E402
from quadlink.core.model import coefficients, hover_state, rk4_steps  # noqa: E402
from quadlink.core.params import load_airframe, load_gains  # noqa: E402
from quadlink.sim.closedloop import simulate  # noqa: E402


def _per_call_us(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, metavar="S", help="simulated seconds (default 20)")
    ap.add_argument("--repeat", type=int, default=3, metavar="K", help="best of K runs (default 3)")
    ap.add_argument("--rate-hz", type=float, default=250.0, metavar="HZ")
    ap.add_argument("--physics-hz", type=float, default=1000.0, metavar="HZ")
    a = ap.parse_args(argv)
    if not (a.duration > 0 and a.repeat >= 1 and a.rate_hz > 0 and a.physics_hz > 0):
        print("bench/offline.py: --duration, --rate-hz, --physics-hz must be > 0 and --repeat >= 1", file=sys.stderr)
        return 2
    af, g = load_airframe(), load_gains()
    simulate(af, g, (10.0, 10.0, 10.0), 1.0, rate_hz=a.rate_hz, physics_hz=a.physics_hz)   # warm-up
    best = best_cpu = float("inf")
    for _ in range(a.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = simulate(af, g, (10.0, 10.0, 10.0), a.duration, rate_hz=a.rate_hz, physics_hz=a.physics_hz)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    sim_s = float(res.col("t")[-1])
    ticks = len(res.log)
    # breakdown of one controller tick
    c = coefficients(af)
    ctl = make_controller("smc", af, g, a.rate_hz, coeffs=c)
    x = hover_state()
    st, ref = VehicleState.from_model(x), Reference((10.0, 10.0, 10.0))
    ctl.reset(st, ref)
    n_sub = int(round(a.physics_hz / a.rate_hz))
    w = [af.omega_hover_rad_s] * 4
    n = 3000
    us_ctl = _per_call_us(lambda: ctl.update(st, ref, 0.0), n)
    us_mix = _per_call_us(lambda: mix(6.4, 0.01, -0.01, 0.001, c), n)
    us_phys = _per_call_us(lambda: rk4_steps(0.0, x, w, c, 1.0 / a.physics_hz, n_sub), n)
    per_tick = best / ticks * 1e6
    print(f"bench/offline.py: Python {platform.python_version()} on {platform.machine()}, "
          f"physics {a.physics_hz:g} Hz (RK4), controller {a.rate_hz:g} Hz, {sim_s:g} s simulated, best of {a.repeat}")
    print(f"per tick: {per_tick:.1f} us total = physics {us_phys:.1f} ({n_sub} RK4 steps) + controller {us_ctl:.1f}"
          f" + mixer {us_mix:.1f} + loop/logging {max(per_tick - us_phys - us_ctl - us_mix, 0.0):.1f}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"CPU seconds per simulated second: {best_cpu / sim_s:.4f} ({sim_s / best_cpu:.1f}x); "
          f"1-min load average {load:.2f} on {os.cpu_count()} CPUs (other load slows the wall figure)")
    print(f"wall seconds per simulated second: {best / sim_s:.4f}")
    print(f"real-time factor: {sim_s / best:.1f}x (issue 2 target: >= 50x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
