"""Where a nominal step's settling time goes against the bang-bang bound, axis by axis (docs/control.md 11.3, "Session 7").

    python bench/time_budget.py [GAINS] [--target=X,Y,Z] [--set '{"FIELD": VALUE}'] [--every S]

GAINS: a bundled name (default robust) or a .toml path; --set overrides Gains fields. Flies the step offline (nominal OS4,
calm, `quadlink simulate`'s loop) with the shapers' raw states recorded and prints, per moving axis, the 2 % band entry
(settling) of: the bang-bang bound (quadlink.analysis.bangbang), the raw shaper (its plan), the jerk-filtered reference
(+ T/2), for x/y the reference the feedback compares with (+ xy_feedback_delay_s), and the vehicle -- each difference is
a cost in seconds. Then the vertical plan's phases (accelerating up or down, braking, at rest) with their duration and
the x/y reference's mean acceleration budget in each: the tilt room the vertical plan leaves the horizontal move.
--every S also prints the trace every S seconds. S6 on [10, 10, 10] (robust.toml, at 74dcb74): x bound 2.492 s, raw
plan 3.136, filtered 3.204, delayed 3.340, vehicle 3.344 s (1.342x); z bound 1.748 s, raw 2.260, filtered 2.328, vehicle
2.328 s (1.331x); phases: accelerating 0-0.864 s (x/y budget 5.39 m/s^2), braking 0.868-2.952 s (3.60; 3.0 while it
brakes at 4.7, the rest is the final linear approach), rest (5.82). bench/gains_front/S7_C.toml: x vehicle 3.224 s
(1.294x), z 2.260 s (1.293x). A negative target: --target=-3,-3,-3.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from quadlink.analysis import bangbang
from quadlink.control import reference as ref
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.closedloop import simulate

BAND = 0.02


def band_entry(t, sig, d):
    """First time after which |sig - d| <= 2 % of |d| until the end (None if it ends outside)."""
    out = np.nonzero(np.abs(sig - d) > BAND * abs(d))[0]
    if out.size == 0:
        return 0.0
    return None if out[-1] + 1 >= len(t) else float(t[out[-1] + 1])


def fly(gains, target, duration_s):
    """The step with the shapers' raw (r, v, a), their filtered outputs and the x/y budgets recorded per tick."""
    rec = {"xy": [], "z": []}
    ps, ss = ref.PlanarShaper.step, ref.StepShaper.step

    def planar(self, tx, ty, a_lim=None, a_brake=None):
        out = ps(self, tx, ty, a_lim, a_brake)
        rec["xy"].append((self.rx, self.ry, a_lim if a_lim is not None else np.nan, out[0], out[3]))
        return out

    def step(self, target_z):
        out = ss(self, target_z)
        rec["z"].append((self.r, self.v, self.a, out[0]))
        return out
    ref.PlanarShaper.step, ref.StepShaper.step = planar, step
    try:
        res = simulate(load_airframe(), gains, target, duration_s)
    finally:
        ref.PlanarShaper.step, ref.StepShaper.step = ps, ss
    n = len(res.col("t"))
    return res, np.array(rec["xy"][:n], float), np.array(rec["z"][:n], float)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gains", nargs="?", default="robust")
    ap.add_argument("--target", default="10,10,10")
    ap.add_argument("--set", default="{}")
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--every", type=float, default=0.0)
    a = ap.parse_args(argv)
    try:
        target = tuple(float(v) for v in a.target.split(","))
        if len(target) != 3:
            raise ValueError("--target needs X,Y,Z")
        g = load_gains(a.gains).replace(**json.loads(a.set))
    except (ValueError, TypeError) as e:
        print(f"bench/time_budget.py: {e}", file=sys.stderr)
        return 2
    res, xy, z = fly(g, target, a.duration)
    t = res.col("t")
    b = bangbang.bounds(load_airframe(), g.tilt_max_deg, target)
    print(f"{a.gains} {a.set} target {target}: 2 % band entry [s] (x bound)")
    cols = {"x": (xy[:, 0], xy[:, 3], res.col("xr"), res.col("x")), "y": (xy[:, 1], xy[:, 4], res.col("yr"), res.col("y")),
            "z": (z[:, 0], z[:, 3], None, res.col("z"))}
    for i, ax in enumerate("xyz"):
        d = target[i]
        if d == 0.0:
            continue
        bound = b[ax]["settling_time_s"]
        raw, filt, lagged, veh = cols[ax]
        cells = [("bound", bound), ("raw plan", band_entry(t, raw, d)), ("jerk-filtered", band_entry(t, filt, d))]
        if lagged is not None:
            cells.append(("feedback's (delayed)", band_entry(t, lagged, d)))
        cells.append(("vehicle", band_entry(t, veh, d)))
        print(f"  {ax}: " + ", ".join(f"{k} {v:.3f}" + (f" ({v / bound:.3f}x)" if v is not None and bound else "")
                                      if v is not None else f"{k} never" for k, v in cells))
    # the vertical plan's phases and the tilt room they leave the x/y reference
    v, acc, lim = z[:, 1], z[:, 2], xy[:, 2]
    phase = np.where(np.abs(v) < 1e-3, "rest", np.where(acc * np.sign(v) > 1e-6, "accelerating",
                                                     np.where(acc * np.sign(v) < -1e-6, "braking", "cruise")))
    print("  vertical plan phases (x/y budget mean [m/s^2]):")
    k = 0
    while k < len(t):
        j = k
        while j + 1 < len(t) and phase[j + 1] == phase[k]:
            j += 1
        if t[j] - t[k] >= 0.02 or phase[k] != "rest":
            print(f"    {t[k]:6.3f}-{t[j]:6.3f} s {phase[k]:<12} a_z {np.mean(acc[k:j + 1]):+6.2f}  budget "
                  f"{np.nanmean(lim[k:j + 1]):5.2f}")
        k = j + 1
        if phase[k - 1] == "rest" and np.all(np.abs(v[k:]) < 1e-3):
            break
    if a.every > 0:
        step = max(int(round(a.every / (t[1] - t[0]))), 1)
        for i in range(0, len(t), step):
            print(f"    t {t[i]:5.2f} z raw {z[i, 0]:7.3f} v {z[i, 1]:6.2f} a {z[i, 2]:6.2f} | veh z {res.col('z')[i]:7.3f}"
                  f" | x raw {xy[i, 0]:7.3f} budget {xy[i, 2]:5.2f} | veh x {res.col('x')[i]:7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
