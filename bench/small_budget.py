"""Where a small step's settling goes (issue 14, session 13): per moving horizontal axis, the yardstick and what the
flight adds to it, measured -- nothing is asserted here.

For each autopilot x output x step (lockstep, nominal) the script flies the step twice, with `quadlink fly`'s
defaults and with the freeze guard off (`--freeze-hold 0`), and prints, in seconds from the step's start:

    off      the yardstick: offline `quadlink simulate --switch sat` settling (the paper's gains; testkit.flightjudge)
    plan     when the plan itself (the x/y shaper of the flown gains, robust_inner by default, offline: the xr / yr
             of `simulate` on the default airframe) enters the 2 % band for good -- a vehicle that followed the plan
             exactly settles then
    lag      the x/y reference lag the flight reported (offboard/inner.reference_lag_s: the plan is delayed by it)
    ideal    plan + lag: a vehicle that followed the delayed plan exactly
    noguard  the flight's settling with the freeze guard off
    flown    the flight's settling as flown (the guard on)
and the shares: tracking = noguard - ideal (the vehicle trailing its delayed plan), guard = flown - noguard.
A ratio column gives each over `off` (the pass criterion is flown <= 1.6 x off).

    PYTHONPATH=$PWD .venv/bin/python bench/small_budget.py --steps "-0.63,0.00,-0.11@51;0.63,0.08,-0.13@113"
    PYTHONPATH=$PWD .venv/bin/python bench/small_budget.py --autopilots px4 --outputs rates --steps "0.5,0.5,-0.3"
"""
from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(ROOT / "bench"))

from matrix import join_dash_values  # noqa: E402  (bench/matrix.py)

from testkit import flightmatrix as fm  # noqa: E402
from testkit.flightjudge import flown_gains, offline  # noqa: E402

BAND = 0.02                      # the settling band: 2 % of the step (quadlink.analysis.metrics)
MOVING_M = fm.MOVING_M              # an axis moves when its step is at least this [m] (the judge's)
_LAG = re.compile(r"x/y reference lag (\d+) ms")


def band_entry_s(t, r, target: float, start: float = 0.0) -> float:
    """The first time after which r stays within BAND x |target - start| of target [s]; nan if it never does."""
    tol = BAND * abs(target - start)
    out = np.nonzero(np.abs(np.asarray(r) - target) > tol)[0]
    if not len(out):
        return float(t[0])
    return float(t[out[-1] + 1]) if out[-1] + 1 < len(t) else math.nan


def plan_entry_s(step: str, gains) -> dict:
    """{axis: band_entry_s of the plan (xr / yr of the offline closed loop with these gains)} for x and y."""
    from quadlink.core.frames import flip_vec
    from quadlink.core.params import load_airframe
    from quadlink.sim.closedloop import simulate
    ned, yaw = fm.parse_step(step)
    tgt = flip_vec(ned)
    res = simulate(load_airframe(), gains, tgt, 8.0, yaw_rad=math.radians(-(yaw or 0.0)))
    t = res.col("t")
    return {a: band_entry_s(t, res.col(a + "r"), tgt[i]) for i, a in enumerate("xy")}


def reported_lag_s(case_dir: Path) -> float:
    """The x/y reference lag fly printed at configure [s] (nan if it printed none)."""
    try:
        m = _LAG.search((case_dir / "fly.stderr").read_text())
    except OSError:
        return math.nan
    return int(m.group(1)) / 1000.0 if m else math.nan


def case_dir(out: Path, case) -> Path:
    return out / case.name.replace("/", "_").replace(":", "-").replace("@", "at")   # as flightmatrix.run_all


def budget_rows(flown, noguard, out_flown: Path) -> list:
    rows = []
    for o, og in zip(flown, noguard):
        c = o.case
        ned, _ = fm.parse_step(c.step)
        plan = plan_entry_s(c.step, flown_gains(c))
        off, _ = offline(c.step)
        lag = reported_lag_s(case_dir(out_flown, c))
        for i, a in enumerate("xy"):
            if abs(ned[i]) < MOVING_M:
                continue
            to = (off.get(a) or {}).get("settling_time_s")
            ts = ((o.metrics or {}).get(a) or {}).get("settling_time_s")
            tn = ((og.metrics or {}).get(a) or {}).get("settling_time_s")
            rows.append({"case": f"{c.autopilot}/{c.output}/{c.step}", "axis": a, "off": to, "plan": plan[a],
                         "lag": lag, "ideal": plan[a] + lag, "noguard": tn, "flown": ts})
    return rows


def _f(v, fmt="{:.2f}"):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def table(rows) -> str:
    out = ["| case | axis | off s | plan s | lag s | ideal s (x) | no guard s (x) | flown s (x) | tracking s | guard s |",
           "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        to = r["off"]

        def x(v):
            return f"{_f(v)} ({_f(v / to if v is not None and to else None)})"
        trk = r["noguard"] - r["ideal"] if r["noguard"] is not None else None
        grd = r["flown"] - r["noguard"] if r["flown"] is not None and r["noguard"] is not None else None
        out.append(f"| {r['case']} | {r['axis']} | {_f(to)} | {_f(r['plan'])} | {_f(r['lag'], '{:.3f}')} | "
                   f"{x(r['ideal'])} | {x(r['noguard'])} | {x(r['flown'])} | {_f(trk)} | {_f(grd)} |")
    return "\n".join(out)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--autopilots", default="px4,ardupilot")
    p.add_argument("--outputs", default="attitude,rates")
    p.add_argument("--steps", required=True, help="';'-separated N,E,D[@YAW] (NED)")
    p.add_argument("--fly-arg", action="append", default=[], help="extra quadlink fly argument (repeatable)")
    p.add_argument("--out", default=None, help="directory for the flights (default: a temp dir)")
    # "--steps -0.6,0,-0.1": a value that begins with "-" and a digit is the value (bench/matrix.py's reading)
    return p.parse_args(join_dash_values(sys.argv[1:] if argv is None else argv))


def main(argv=None) -> int:
    a = parse_args(argv)
    fly = tuple(["--no-plots"] + a.fly_arg)
    cases = [fm.Case(ap, o, s, "nominal", (), fly) for ap in a.autopilots.split(",") for o in a.outputs.split(",")
             for s in a.steps.split(";")]
    unguarded = [fm.Case(c.autopilot, c.output, c.step, c.condition, (), fly + ("--freeze-hold", "0")) for c in cases]
    root = Path(a.out) if a.out else fm.tmpdir("small-budget-")
    print(f"{2 * len(cases)} flights -> {root}", file=sys.stderr)
    flown = fm.run_all(cases, root / "flown")
    noguard = fm.run_all(unguarded, root / "noguard")
    print(table(budget_rows(flown, noguard, root / "flown")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
