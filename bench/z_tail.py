"""Issue 10's z settling tail on one seed: which vehicles make the z p95, and how far each is from physics.

    quadlink montecarlo --runs 1000 --vary mass=0.3,inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 3,1 --duration 10
                        --seed S --out DIR
    python bench/z_tail.py DIR --seed S [--joint 4] [--json FILE]

Reads DIR/runs.npz (every run's parameters and settling times; run i = (seed, i), quadlink.studies.montecarlo.sample)
and prints, against the limit 1.6 x the nominal bang-bang z bound (docs/control.md 8):

* per T/W bin: how many runs, their median z settling, how many are above the limit, the median of their z-alone oracle
  (bench/z_oracle.z_alone: full rotors then off, rotor lag, drag, the run's gust -- no controller can be faster) and the
  median gap flown - oracle;
* the runs of ranks p90..p99 (those that set the p95): T/W, motor lag, mass range;
* the 20 runs around the p95 rank, each with its oracle and gap; with --joint N also the x/y-coupled bound of the N runs
  nearest the p95 rank (z_oracle.JointLP: x/y inside its 1.6 x limit too; ~5-30 s per run).

The p95 fails when more than 5 % of the runs are above the limit; the bins say which vehicles those are, the gaps
whether they are physics (gap ~ 0: no controller meets the limit for them) or the controller's.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import z_oracle  # noqa: E402  (bench/ sibling)

from quadlink.analysis.bangbang import bounds  # noqa: E402
from quadlink.core.params import load_airframe, load_gains  # noqa: E402

log = logging.getLogger("z_tail")
TW_BINS = (0.0, 1.3, 1.4, 1.5, 1.6, 1.8, math.inf)


def load_runs(out_dir: Path) -> dict:
    """runs.npz of a `quadlink montecarlo --out` directory, in run-index order."""
    with np.load(out_dir / "runs.npz") as d:
        runs = {k: np.asarray(d[k]) for k in d.files}
    order = np.argsort(runs["index"])
    return {k: v[order] for k, v in runs.items()}


def bins(z, tw, oracle, limit):
    """Rows (lo, hi, n, z median, n above limit, oracle median, gap median) per T/W bin with runs."""
    rows = []
    for lo, hi in zip(TW_BINS[:-1], TW_BINS[1:]):
        m = (tw >= lo) & (tw < hi)
        if m.any():
            rows.append((lo, hi, int(m.sum()), float(np.median(z[m])), int(np.sum(z[m] > limit)),
                         float(np.median(oracle[m])), float(np.median(z[m] - oracle[m]))))
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("out_dir", type=Path, help="a quadlink montecarlo --out directory (issue 10's population)")
    p.add_argument("--seed", type=int, required=True, help="the seed that montecarlo flew")
    p.add_argument("--joint", type=int, default=0, metavar="N", help="x/y-coupled bound of the N runs nearest p95")
    p.add_argument("--json", default=None, help="write the per-run figures here")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    try:
        runs = load_runs(a.out_dir)
    except (OSError, KeyError, ValueError) as e:
        p.error(f"cannot read {a.out_dir}/runs.npz: {e}")
    n = runs["index"].size
    veh = z_oracle.vehicles(a.seed, n)
    if not np.allclose(veh["tw"], runs["thrust_to_weight"]):
        p.error(f"{a.out_dir} is not issue 10's population at seed {a.seed} (thrust-to-weight ratios differ)")
    gains = load_gains(None)
    nb = bounds(load_airframe(None), gains.tilt_max_deg, z_oracle.TARGET)
    bz, bxy = nb["z"]["settling_time_s"], nb["x"]["settling_time_s"]
    limit = z_oracle.LIMIT_RATIO * bz
    z, tw = runs["z_settling_time_s"], runs["thrust_to_weight"]
    oracle = z_oracle.z_alone(veh)
    p95 = float(np.percentile(z, 95))
    log.info("seed %d: z p95 %.3f s = %.3fx (limit %.3f s); %d of %d runs above (p95 met if <= %d); z-alone oracle "
             "p95 %.3fx, %d above", a.seed, p95, p95 / bz, limit, int(np.sum(z > limit)), n, int(0.05 * n),
             float(np.percentile(oracle, 95)) / bz, int(np.sum(oracle > limit)))
    for lo, hi, k, zm, above, om, gap in bins(z, tw, oracle, limit):
        log.info("  T/W [%.1f, %.1f): %4d runs, z median %.3f s, %3d above the limit; oracle median %.3f s, gap %+.3f s",
                 lo, hi, k, zm, above, om, gap)
    order = np.argsort(z)
    tail = order[int(0.90 * n):int(0.99 * n)]
    log.info("  ranks p90-p99: T/W %.3f-%.3f, motor lag %.1f-%.1f ms, mass %.3f-%.3f kg", tw[tail].min(),
             tw[tail].max(), 1e3 * runs["motor_tau_s"][tail].min(), 1e3 * runs["motor_tau_s"][tail].max(),
             runs["mass_kg"][tail].min(), runs["mass_kg"][tail].max())
    k95 = int(0.95 * n)
    near = order[max(k95 - 10, 0):k95 + 10]
    joint = {}
    if a.joint > 0:
        for i in sorted(near, key=lambda j: abs(int(np.nonzero(order == j)[0][0]) - k95))[:a.joint]:
            lp = z_oracle.JointLP(veh, int(i), z_oracle.LIMIT_RATIO * bxy, gains.tilt_max_deg)
            joint[int(i)] = lp.least_z(float(oracle[i]), float(oracle[i]) + 0.6, 6)
    for i in near:
        extra = f" joint {joint[int(i)]:.3f} s" if int(i) in joint else ""
        log.info("    run %4d z %.3f s T/W %.3f tau %4.1f ms m %.3f kg wind %+.1f,%+.1f m/s | oracle %.3f s gap %+.3f s%s"
                 " | x/y %.2f/%.2f s", i, z[i], tw[i], 1e3 * runs["motor_tau_s"][i], runs["mass_kg"][i],
                 runs["wind_x_m_s"][i], runs["wind_y_m_s"][i], oracle[i], z[i] - oracle[i], extra,
                 runs["x_settling_time_s"][i], runs["y_settling_time_s"][i])
    if a.json:
        Path(a.json).write_text(json.dumps({"seed": a.seed, "limit_s": limit, "z_s": z.tolist(), "tw": tw.tolist(),
                                            "z_alone_s": oracle.tolist(), "joint_s": joint}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
