"""Batch engine throughput: closed-loop vehicle-steps per second on one core.

    python bench/batch.py [--vehicles N ...] [--seconds S] [--repeat K]

A vehicle-step is one physics step (RK4 at 1 kHz) of one vehicle inside the full closed loop: the SMC
cascade and the mixer at 250 Hz (every 4th step), the streaming step metrics and chattering figures, the
divergence check -- exactly what `quadlink montecarlo` runs per vehicle (quadlink.sim.batch.simulate_batch),
here the paper's [10, 10, 10] step with the nominal controller on the nominal OS4. One process, numpy
single-threaded (elementwise numpy is single-threaded anyway; the BLAS thread variables are pinned to 1).
Best of --repeat runs for the table. Printed beside it: the offline single-vehicle loop (quadlink.sim.closedloop.simulate) as a
real-time factor and in the same unit, and the batch/float ratio from --rounds rounds of the two run back to
back (median of the per-round ratios). The last line is `vehicle-steps/s: <number>` for the largest N.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadlink.sim.batch import Stacked, simulate_batch  # noqa: E402
from quadlink.core.params import load_airframe, load_gains  # noqa: E402
from quadlink.sim.closedloop import simulate  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, nargs="+", default=[1, 100, 1000, 10000], metavar="N")
    ap.add_argument("--seconds", type=float, default=1.0, metavar="S", help="simulated seconds per run (default 1)")
    ap.add_argument("--repeat", type=int, default=2, metavar="K", help="best of K (default 2)")
    ap.add_argument("--rounds", type=int, default=5, metavar="R",
                    help="side-by-side rounds (float loop, then batch at the largest N) for the ratio (default 5)")
    ap.add_argument("--float-seconds", type=float, default=60.0, metavar="S",
                    help="simulated seconds of each float-loop run (default 60: long enough to average load)")
    a = ap.parse_args(argv)
    if any(n < 1 for n in a.vehicles) or not a.seconds > 0 or a.repeat < 1 or a.rounds < 1 \
            or not a.float_seconds > 0:
        print("bench/batch.py: --vehicles must be >= 1, --seconds > 0, --repeat >= 1, --rounds >= 1, --float-seconds > 0", file=sys.stderr)
        return 2
    af, g = load_airframe(), load_gains()
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})     # one core
    except (AttributeError, OSError):
        pass

    # offline single-vehicle loop (the core issue's figure), same schedule, measured over a long run
    dur = a.float_seconds
    best = min(_timed(lambda: simulate(af, g, duration_s=dur)) for _ in range(a.repeat))
    rtf = dur / best
    scalar_vs = dur * 1000.0 / best
    print(f"offline single vehicle (quadlink.sim.closedloop.simulate, {dur:g} s, 1 kHz physics): {best:.3f} s wall, "
          f"real-time factor {rtf:,.0f}x, {scalar_vs:,.0f} vehicle-steps/s")
    print(f"{'N':>7} {'sim s':>6} {'wall s':>8} {'vehicle-steps/s':>16} {'ns/vehicle-step':>16} {'RTF/vehicle':>12}")
    last = None
    for n in a.vehicles:
        plant = Stacked.broadcast(af, n)
        walls = []
        for _ in range(a.repeat):
            res = simulate_batch(plant, g, duration_s=a.seconds, model=af)
            walls.append(res.wall_s)
        wall = min(walls)
        steps = res.vehicle_steps
        vs = steps / wall
        print(f"{n:>7} {res.duration_s:>6.2f} {wall:>8.3f} {vs:>16,.0f} {1e9 / vs:>16.1f} "
              f"{res.duration_s * n / wall:>12,.1f}", flush=True)
        last = vs
    print(f"offline single-vehicle real-time factor: {rtf:,.0f}x")
    # The ratio, side by side: --rounds rounds of (float loop, batch at the largest N) back to back, so a load
    # change hits both members of a pair; the median of the per-round ratios and the ratio of the bests.
    n = a.vehicles[-1]
    plant = Stacked.broadcast(af, n)
    ratios, floats, batches = [], [], []
    for _ in range(a.rounds):
        f_vs = dur * 1000.0 / _timed(lambda: simulate(af, g, duration_s=dur))
        res = simulate_batch(plant, g, duration_s=a.seconds, model=af)
        b_vs = res.vehicle_steps / res.wall_s
        floats.append(f_vs)
        batches.append(b_vs)
        ratios.append(b_vs / f_vs)
    ratios.sort()
    med = ratios[len(ratios) // 2] if len(ratios) % 2 else 0.5 * (ratios[len(ratios) // 2 - 1] + ratios[len(ratios) // 2])
    print(f"side by side, {a.rounds} rounds at N={n}: float loop {min(floats):,.0f}-{max(floats):,.0f}, "
          f"batch {min(batches):,.0f}-{max(batches):,.0f} vehicle-steps/s; per-round ratio "
          f"{ratios[0]:.1f}-{ratios[-1]:.1f}x")
    print(f"batch/float throughput ratio at N={n}: {med:.1f}x (median of {a.rounds} side-by-side rounds; "
          f"best batch / best float {max(batches) / max(floats):.1f}x) (issue 12 target: >= 30x at N = 10,000)")
    print(f"vehicle-steps/s: {last:.0f}")
    return 0


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


if __name__ == "__main__":
    sys.exit(main())
