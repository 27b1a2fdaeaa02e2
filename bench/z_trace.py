"""Re-fly chosen Monte Carlo vehicles of issue 10's sweep and show where their z settling goes.

    python bench/z_trace.py [GAINS] --seed S --runs I,J,... [--set '{"FIELD": VALUE}'] [--every S] [--slowest N]

Each run i is the vehicle (and wind) of `quadlink montecarlo --runs 1000 --vary mass=0.3,inertia=0.3,motor_tau=0.02,
omega_max=0.1 --wind 3,1 --seed S` (quadlink.studies.montecarlo.sample: run i depends only on (seed, i)), flown on the
batch engine with the vertical shaper's raw plan (r, v, a, its up limit a_max and climb braking;
the x/y plan's distance, speed, budget and braking deceleration), the thrust-scale
estimate kappa_hat and the rotors' clipping recorded. Printed per run: T/W, motor lag, the z settling (vehicle) next to
the z-alone oracle (bench/z_oracle.py) and the band entry of the raw plan, the largest lag of the vehicle behind its
reference, and with --every a trace. --slowest N picks the N runs with the lowest thrust-to-weight ratio (the weak vehicles).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import sys

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import z_oracle  # noqa: E402  (bench/ sibling)

from quadlink.analysis.bangbang import bounds  # noqa: E402
from quadlink.control import reference as ref  # noqa: E402
from quadlink.control.registry import flown_gains  # noqa: E402
from quadlink.core.params import load_airframe, load_gains  # noqa: E402
from quadlink.sim.batch import Wind, simulate_batch  # noqa: E402
from quadlink.sim.closedloop import LOG_COLUMNS  # noqa: E402
from quadlink.studies.montecarlo import sample  # noqa: E402

log = logging.getLogger("z_trace")
COL = {c: k for k, c in enumerate(LOG_COLUMNS)}


def take_wind(w: Wind, idx) -> Wind:
    return Wind(w.mean[:, idx], w.amp[:, :, idx], w.freq_hz[:, :, idx], w.phase[:, :, idx])


def fly(gains, seed: int, idx, duration_s: float = 10.0):
    """Fly runs idx of the seed's sweep; returns (BatchResult, plan records (ticks, 5, n), params of idx)."""
    sc = z_oracle.scenario(seed)
    n_all = int(max(idx)) + 1
    plant, wind, params = sample(sc, 0, n_all)
    plant, wind = plant.take(idx), take_wind(wind, idx)
    rec, rxy = [], []
    ss, ps = ref.StepShaper.step, ref.PlanarShaper.step

    def planar(self, tx, ty, a_lim=None, a_brake=None):
        out = ps(self, tx, ty, a_lim, a_brake)
        rxy.append(np.stack(np.broadcast_arrays(np.hypot(self.rx, self.ry), np.hypot(self.vx, self.vy),
                                                np.nan if a_lim is None else a_lim,
                                                np.nan if a_brake is None else a_brake)))
        return out

    def step(self, target_z):
        out = ss(self, target_z)
        bc = self.a_brake_climb if self.a_brake_climb is not None else self.a_neg
        rec.append(np.stack(np.broadcast_arrays(self.r, self.v, self.a, self.a_max, bc)))
        return out
    ref.StepShaper.step, ref.PlanarShaper.step = step, planar
    try:
        res = simulate_batch(plant, flown_gains(sc.controller, gains), sc.target, duration_s, model=sc.airframe,
                             wind=wind, hold_s=sc.hold_s, record=True)
    finally:
        ref.StepShaper.step, ref.PlanarShaper.step = ss, ps
    return res, np.concatenate([np.array(rec), np.array(rxy)], axis=1), {k: np.asarray(v)[idx] for k, v in params.items()}


def band_entry(t, sig, d, band=0.02):
    out = np.nonzero(np.abs(sig - d) > band * abs(d))[0]
    if out.size == 0:
        return 0.0
    return math.nan if out[-1] + 1 >= len(t) else float(t[out[-1] + 1])


def selection_args(p: argparse.ArgumentParser) -> None:
    """The options that pick Monte Carlo runs (this script and bench/z_authority.py)."""
    p.add_argument("gains", nargs="?", default="robust")
    p.add_argument("--seed", type=int, default=42)
    p.add_argument("--runs", default="", help="run indices, comma separated")
    p.add_argument("--slowest", type=int, default=0, help="the N runs with the lowest thrust-to-weight ratio")
    p.add_argument("--set", default="{}", help="JSON object of Gains fields to override")


def select(p: argparse.ArgumentParser, a):
    """(gains, run indices, their vehicles, their z-alone oracle) from selection_args' options; bad input is a
    one-line usage error (exit 2)."""
    try:
        gains = dataclasses.replace(load_gains(a.gains), **json.loads(a.set))
        idx = [int(s) for s in a.runs.split(",") if s]
        if any(i < 0 or i >= 1000 for i in idx) or not 0 <= a.slowest <= 1000:
            raise ValueError("run indices and --slowest must be in [0, 1000)")
    except (ValueError, TypeError) as e:           # ParamError is a ValueError; json errors too
        p.error(f"bad --runs / --set / gains: {e}")
    if not idx and not a.slowest:
        p.error("give --runs I,J,... or --slowest N")
    veh = z_oracle.vehicles(a.seed, 1000)
    if a.slowest:
        idx += [int(i) for i in np.argsort(veh["tw"])[:a.slowest]]
    idx = sorted(set(idx))
    sub = {k: (v[idx] if isinstance(v, np.ndarray) else v) for k, v in veh.items()}
    sub["wind"] = take_wind(veh["wind"], idx)
    return gains, idx, sub, z_oracle.z_alone(sub)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    selection_args(p)
    p.add_argument("--every", type=float, default=0.0, help="print the trace every S seconds")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    gains, idx, sub, oracle = select(p, a)
    res, plan, prm = fly(gains, a.seed, idx)
    nb = bounds(load_airframe(None), gains.tilt_max_deg, z_oracle.TARGET)["z"]["settling_time_s"]
    t = res.log[:, COL["t"], 0]
    for j, i in enumerate(idx):
        z, zr = res.log[:, COL["z"], j], res.log[:, COL["zr"], j]
        raw = band_entry(t, plan[:len(t), 0, j], 10.0)
        lag = float(np.max(zr - z))
        ts = res.settling_s["z"][j]
        log.info("run %4d T/W %.3f tau %4.1f ms m %.3f: z %.3f s (%.3fx) oracle %.3f s (%.3fx) gap %+.3f | raw plan %.3f s, "
                 "max lag %.2f m, x/y %.3f/%.3f s", i, prm["thrust_to_weight"][j], 1e3 * prm["motor_tau_s"][j],
                 prm["mass_kg"][j], ts, ts / nb, oracle[j], oracle[j] / nb, ts - oracle[j], raw, lag,
                 res.settling_s["x"][j], res.settling_s["y"][j])
        if a.every > 0:
            k_every = max(int(round(a.every / (t[1] - t[0]))), 1)
            for k in range(0, min(len(t), int(4.0 / (t[1] - t[0]))), k_every):
                log.info("   t %.2f z %6.2f vz %5.2f | ref %6.2f | plan r %6.2f v %5.2f a %5.2f amax %4.2f bc %4.2f | "
                         "U1 %5.2f N | xy %5.2f plan d %5.2f v %5.2f budget %4.2f brake %4.2f", t[k], z[k],
                         res.log[k, COL["vz"], j], zr[k], *plan[k, :5, j], res.log[k, COL["U1"], j],
                         math.hypot(res.log[k, COL["x"], j], res.log[k, COL["y"], j]), *plan[k, 5:, j])
    return 0


if __name__ == "__main__":
    sys.exit(main())
