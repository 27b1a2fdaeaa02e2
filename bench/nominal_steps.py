"""A gains file on many nominal steps of the offline twin, in one batch: worst overshoot over the moving axes.

    python bench/nominal_steps.py GAINS ['[{"FIELD": VALUE, ...}, ...]'] [--random N] [--seed S]

GAINS: a bundled name (robust, paper, ...) or a .toml path; the optional JSON list gives variants (Gains field names,
e.g. {"jerk_filter_s": 0.3}), default the file itself. Steps (paper frame, z up, from rest at the origin): the 14 of
STEPS ([10,10,10] first), or with --random N the [10,10,10] step plus N uniform in [-10, 10]^3 m (seed S, default 7:
steps that `quadlink tune --targets` did not see). Nominal OS4 in calm air, 12 s, settled 1 s before the end.
Prints one line per variant: the worst overshoot and its step, the [10,10,10] overshoot and x / z settling with their
ratio to the bang-bang bound (quadlink.analysis.bangbang), the mean settling and every step's overshoot [%].
docs/history/batch-sessions.md ("Other steps", "Session 6: the reference budget") has the figures:
R11 (bench/gains_front/R11.toml) 35.26 % at (-3, -3, -3), robust.toml S6 0.11 % on the 14 (0.15 / 0.18 % on
--random 20 at seeds 7 / 11).
(At 23baedd the controller turned the coupled plan and the after-z plan on for the whole batch when any vehicle had
it -- E1 on (4, 0, -8): 0.6 % alone, 8.1 % beside a vehicle with coupled_xy_accel_m_s2 2.5; per vehicle since the
fix, tests/test_coupled_reference.py::test_batch_equals_scalar_with_per_vehicle_shares.)
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from quadlink.analysis import bangbang
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch

STEPS = ((10, 10, 10), (5, 5, 0), (-3, -3, -3), (3, -2, 4), (2, 5, 8), (-6, 4, 3), (20, -15, 10), (1, 1, 1), (0, 8, 0),
         (-10, 0, -5), (4, 0, -8), (7, -3, 2), (3, 3, -6), (-2, -7, 1))
# the same 13 steps after [10,10,10], as `quadlink tune --targets` takes them
TARGETS_ARG = ";".join(",".join(str(c) for c in t) for t in STEPS[1:])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gains")
    ap.add_argument("variants", nargs="?", default="[{}]")
    ap.add_argument("--random", type=int, default=0, metavar="N")
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args(argv)
    af = load_airframe()
    base = load_gains(a.gains)
    variants = json.loads(a.variants)
    steps = list(STEPS) if not a.random else [(10.0, 10.0, 10.0)] + [
        tuple(float(round(c, 1)) for c in t) for t in np.random.default_rng(a.seed).uniform(-10, 10, (a.random, 3))]
    n = len(steps)
    gs = [base.replace(**v) for v in variants for _ in steps]
    tg = np.array([t for _ in variants for t in steps], float)
    r = simulate_batch(Stacked.broadcast(af, len(gs)), Stacked.of(gs), (tg[:, 0], tg[:, 1], tg[:, 2]), 12.0,
                       model=af, hold_s=1.0)
    bound = bangbang.bounds(af, base.tilt_max_deg, steps[0])
    for j, v in enumerate(variants):
        rows = []
        for i, t in enumerate(steps):
            k = j * n + i
            ov = max(float(r.overshoot_pct[ax][k]) for ax, c in zip("xyz", t) if c != 0)
            ts = max(float(r.settling_s[ax][k]) for ax, c in zip("xyz", t) if c != 0)
            rows.append((ov, ts, t))
        worst = max(rows, key=lambda x: (np.nan_to_num(x[0], nan=np.inf)))
        tx, tz = float(r.settling_s["x"][j * n]), float(r.settling_s["z"][j * n])
        print(f"{json.dumps(v)}: worst overshoot {worst[0]:.2f} % at {worst[2]}; [10,10,10] overshoot "
              f"{rows[0][0]:.2f} %, settling x {tx:.2f} s ({tx / bound['x']['settling_time_s']:.2f}x) "
              f"z {tz:.2f} s ({tz / bound['z']['settling_time_s']:.2f}x); mean settling "
              f"{np.mean([x[1] for x in rows]):.2f} s; " + " ".join(f"{x[0]:.1f}" for x in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
