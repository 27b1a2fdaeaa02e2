"""How fast may a small step settle under the freeze guard, and how sharp is its yardstick (issue 14, session 20):
offline, no flight -- nothing is asserted here.

For each step (NED N,E,D[@YAW]) the script prints

    off 2 %      the yardstick: offline `quadlink simulate` settling of each moving horizontal axis (testkit.flightjudge)
    1.5 / 2.5 %  the same offline flight judged on a 1.5 % / 2.5 % band: a small step's offline loop overshoots by
                 1-2 % and sags back 1.4-1.7 % below the target, so a band a few tenths of a percent narrower
                 doubles the yardstick (the ratio is bimodal there: docs/flying-real-vehicles.md "Session 20")
    plan         the earliest a guard-compliant x/y plan reaches the 2 % band of the x/y move d0: it accelerates at
                 min(a_max, the freeze guard's hold limit braking.accel_limit(d, v, T, L, b, margin)) -- the
                 acceleration that, held for the freeze T and reacted to after L, still stops within the margin past
                 the target (FreezeGovernor.apply) -- and brakes on sqrt(2 b d) to the band edge: no jerk limit, no
                 smoothing, no final linear tail, the guard's largest braking room (hover) -- a lower bound on what
                 the raw x/y reference of `fly` can do
    bound x      (plan + the x/y reference lag) / off: no flight that follows its plan through the inner loop's lag
                 settles sooner; above 1.6 the miss is the guard's (or the yardstick's), not the tracking's

    PYTHONPATH=$PWD .venv/bin/python bench/small_bound.py --steps "0.52,-0.49,-0.53@-59;-0.63,0.00,-0.11@51"
    PYTHONPATH=$PWD .venv/bin/python bench/small_bound.py --steps "0.13,1.18,-1.12@-137" --margin 1.0
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from matrix import join_dash_values  # noqa: E402  (bench/matrix.py)

from quadlink.offboard.braking import Braking, accel_limit  # noqa: E402
from testkit import flightmatrix as fm  # noqa: E402

# fly's defaults (robust_inner.toml, PX4 attitude output; printed by `fly` at configure): the freeze hold 0.6 s + the
# guard's 0.05 s detection, the x/y reaction 254 ms, margin 0.5 m, the x/y shaper's a_max 6 m/s^2, the envelope at hover
# 4.81 m/s^2 (FreezeGovernor.xy_braking's largest stage), the x/y reference lag 234 ms
HOLD_S, REACTION_S, MARGIN_M, A_MAX, B_HOVER, LAG_S = 0.65, 0.254, 0.5, 6.0, 4.81, 0.234


def plan_arrival_s(d0: float, margin_m: float = MARGIN_M, hold_s: float = HOLD_S, lag_s: float = REACTION_S,
                   a_max: float = A_MAX, b: float = B_HOVER, guard: bool = True, band: float = 0.02,
                   dt: float = 5e-4) -> float:
    """Earliest time [s] a plan from rest reaches band x d0 of its target d0 [m] away (module docstring)."""
    edge = band * d0
    x = v = t = 0.0
    brk = Braking(b)
    while t < 20.0:
        d = d0 - x
        if d <= edge:
            return t
        a = min(a_max, accel_limit(d, v, hold_s, lag_s, brk, margin_m)) if guard else a_max
        v_brake = math.sqrt(2.0 * b * (d - edge))
        v = min(max(v + a * dt, 0.0), v_brake)
        x += v * dt
        t += dt
    return math.nan


def band_entry_s(t, p, target: float, band: float) -> float:
    """First time after which p stays within band x |target| of target [s]; nan if it never does."""
    out = np.nonzero(np.abs(np.asarray(p) - target) > band * abs(target))[0]
    if not len(out):
        return float(t[0])
    return float(t[out[-1] + 1]) if out[-1] + 1 < len(t) else math.nan


def offline_axes(step: str) -> dict:
    """{axis: (settling at 1.5 %, 2 %, 2.5 %)} of the offline flight (the judge's yardstick) for the moving x/y axes."""
    from quadlink.core.frames import flip_vec
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.sim.closedloop import simulate
    ned, yaw = fm.parse_step(step)
    g = load_gains()
    if g.function == "sign":
        g = g.replace(function="sat")                  # as testkit.flightjudge.offline
    tgt = flip_vec(ned)
    res = simulate(load_airframe(), g, tgt, 20.0, yaw_rad=math.radians(-(yaw or 0.0)))
    t = res.col("t")
    return {a: tuple(band_entry_s(t, res.col(a), tgt[i], bd) for bd in (0.015, 0.02, 0.025))
            for i, a in enumerate("xy") if abs(ned[i]) >= fm.MOVING_M}


def rows(steps: list, margin_m: float, lag_s: float) -> list:
    out = []
    for s in steps:
        ned, _ = fm.parse_step(s)
        d0 = math.hypot(ned[0], ned[1])
        plan = plan_arrival_s(d0, margin_m)
        free = plan_arrival_s(d0, guard=False)
        for a, (t15, t20, t25) in offline_axes(s).items():
            out.append({"step": s, "axis": a, "d0": d0, "off": t20, "off15": t15, "off25": t25, "plan": plan,
                        "free": free, "bound": (plan + lag_s) / t20})
    return out


def table(rs) -> str:
    lines = ["| step | axis | x/y move m | off 2 % s | 1.5 % / 2.5 % s | plan s (no guard) | bound x |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in rs:
        lines.append(f"| {r['step']} | {r['axis']} | {r['d0']:.2f} | {r['off']:.2f} | {r['off15']:.2f} / "
                     f"{r['off25']:.2f} | {r['plan']:.2f} ({r['free']:.2f}) | {r['bound']:.2f} |")
    return "\n".join(lines)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", required=True, help="';'-separated N,E,D[@YAW] (NED)")
    p.add_argument("--margin", type=float, default=MARGIN_M, help="the freeze guard's margin [m] (fly --freeze-margin)")
    p.add_argument("--lag", type=float, default=LAG_S, help="the x/y reference lag [s] (fly prints it at configure)")
    return p.parse_args(join_dash_values(sys.argv[1:] if argv is None else argv))


def main(argv=None) -> int:
    a = parse_args(argv)
    print(table(rows(a.steps.split(";"), a.margin, a.lag)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
