"""Gains judged on many nominal steps at once: the offline twin (nominal OS4, calm air) flies each step of STEPS
from rest, for every gains variant, in one batch (quadlink.sim.batch; batch == scalar is tested elsewhere).

    python bench/nominal_steps.py [--gains robust] ['[{"envelope_fraction": 0.85}, ...]']

Prints one line per variant: the worst overshoot over the axes that move [%] and at which step, the [10,10,10]
overshoot and settling [s], the mean over steps of the slowest moving axis' settling [s], then every step's
worst overshoot in STEPS order. Overrides are Gains field names (`Gains.replace`). Issue 10's Monte Carlo flies
only [10,10,10]; this is the check that the defaults are not tuned to that one step (docs/batch.md, round 5).
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch

# paper frame [m] (x, y, z up), relative to the start: climbs, descents, pure horizontal, short and long
STEPS = [(10, 10, 10), (5, 5, 0), (-3, -3, -3), (3, -2, 4), (2, 5, 8), (-6, 4, 3), (20, -15, 10), (1, 1, 1),
         (0, 8, 0), (-10, 0, -5), (4, 0, -8), (7, -3, 2), (3, 3, -6), (-2, -7, 1)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("variants", nargs="?", default="[{}]", help='JSON list of override dicts (default "[{}]")')
    ap.add_argument("--gains", default="robust", help="bundled gains name or a .toml path (default robust)")
    ap.add_argument("--duration", type=float, default=12.0, help="simulated seconds per step (default 12)")
    a = ap.parse_args(argv)
    af = load_airframe()
    base = load_gains(a.gains)
    variants = json.loads(a.variants)
    gains, targets = [], []
    for v in variants:
        g = base.replace(**{k.split(".")[-1]: x for k, x in v.items()})
        gains += [g] * len(STEPS)
        targets += STEPS
    tg = np.array(targets, float)
    r = simulate_batch(Stacked.broadcast(af, len(gains)), Stacked.of(gains), (tg[:, 0], tg[:, 1], tg[:, 2]),
                       a.duration, model=af, hold_s=1.0)
    for j, v in enumerate(variants):
        rows = []
        for i, t in enumerate(STEPS):
            k = j * len(STEPS) + i
            moving = [ax for ax, c in zip("xyz", t) if c != 0]
            rows.append((max(float(r.overshoot_pct[ax][k]) for ax in moving),
                         max(float(r.settling_s[ax][k]) for ax in moving), t))
        worst = max(rows)
        print(f"{json.dumps(v)}: worst overshoot {worst[0]:.2f} % at {worst[2]}; [10,10,10] {rows[0][0]:.2f} % "
              f"{rows[0][1]:.2f} s; mean settling {np.mean([x[1] for x in rows]):.2f} s; per step "
              + " ".join(f"{x[0]:.1f}" for x in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
