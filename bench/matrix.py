"""The flight matrix of issue 14: vehicles x outputs x steps x conditions, flown over loopback UDP (two real
processes per case, lockstep where the condition allows), judged against the offline closed loop, printed as a
table (and optionally JSON). Nothing is asserted here; tests/test_fly_matrix.py runs a subset in CI.

    .venv/bin/python bench/matrix.py                                   # the whole matrix (~20 min)
    .venv/bin/python bench/matrix.py --autopilots px4 --outputs attitude --steps 3,-2,-4 --conditions nominal
    .venv/bin/python bench/matrix.py --vehicle-arg=--inner-loop --vehicle-arg=paper   # today's twin
    .venv/bin/python bench/matrix.py --vehicle-arg=--physics --vehicle-arg=rotorpy --max-settling-ratio 2
    .venv/bin/python bench/matrix.py --vehicle-arg=--physics --vehicle-arg=rotorpy --vehicle-arg=--rotorpy-param \
        --vehicle-arg=k_w=46.64 --outputs rates --max-settling-ratio 2   # RotorPy ships k_w = 1 (a 1 s rate loop)
    .venv/bin/python bench/matrix.py --steps "2,0,-2@179;3,-2,-4@-135;10,-10,-10@90" --conditions nominal  # other turns

Vehicles that are not quadlink's default airframe (--vehicle-arg=--airframe FILE, --vehicle-arg=--physics
--vehicle-arg=rotorpy [--rotorpy-vehicle NAME]): the settling yardstick is the offline flight of that vehicle's
airframe (the "ts/OS4" column gives the ratio to the default airframe's offline; docs/history/flying-real-vehicles-sessions.md 11.11).
Conditions: nominal (lockstep), slow (real time, telemetry 50 Hz, +20 ms each way through testkit.impair;
slow:HZ[+MS] at HZ Hz and MS ms each way, e.g. slow:30 for the issue's lowest telemetry rate),
stall:S@F (real time, quadlink SIGSTOPped for S s at F x the offline settling time after the step starts),
vfreeze:S@F (lockstep: the same freeze in vehicle time, testkit/vfreeze.py -- reproducible, independent of the load;
vfreeze:S@F+S2@F2 freezes twice in the same step, e.g. a second freeze inside the first one's recovery).
Steps: NED N,E,D[@YAW_DEG]. Pass criteria (testkit/flightmatrix.py): overshoot <= 5 % on every moving axis,
settling <= --max-settling-ratio x offline, exit 0 (landed, disarmed); stalls: within 1 m of the target path
(the path the same case flies without the freeze: its lockstep flight; "vs offline m" is the distance to the
offline trajectory, for reference). Several freeze moments: --conditions stall:0.6@0.2,stall:0.6@0.5,stall:0.6@0.8.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from testkit import flightmatrix as fm  # noqa: E402

DEFAULT_CONDITIONS = "nominal,slow,stall:0.3@0.5,stall:0.6@0.5"


def _fmt(v, f="{:.2f}"):
    return "-" if v is None else f.format(v)


def table(rows) -> str:
    # ts/off: settling / `quadlink simulate`'s (paper gains; what the pass criterion uses), ts/own x/y/z:
    # settling / the same step offline with the gains the flight flew (robust_inner by default)
    # a vehicle that is not quadlink's default airframe (--vehicle-arg=--airframe FILE, --physics rotorpy): ts/off and
    # ts/own are to *its* airframe offline (testkit.flightjudge.vehicle_airframe), ts/OS4 to the default airframe's
    other = any(r.get(f"{a}_ratio_default") is not None for r in rows for a in "xyz")
    out = ["| case | ok | x os % | x ts/off | y os % | y ts/off | z os % | z ts/off | ts/own x/y/z | "
           + ("ts/OS4 x/y/z | " if other else "") + "flips/s | path dev m | vs offline m | note |",
           "|---|---|---:|---:|---:|---:|---:|---:|---|" + ("---|" if other else "") + "---:|---:|---:|---|"]
    for r in rows:
        cells = [r["case"], "yes" if r["ok"] else "NO"]
        for a in "xyz":
            cells += [_fmt(r.get(f"{a}_os")), _fmt(r.get(f"{a}_ratio"))]
        cells.append(" / ".join(_fmt(r.get(f"{a}_ratio_own")) for a in "xyz"))
        if other:
            cells.append(" / ".join(_fmt(r.get(f"{a}_ratio_default")) for a in "xyz"))
        cells += [_fmt(r.get("flips"), "{:.1f}"), _fmt(r.get("path_dev_m")), _fmt(r.get("path_dev_offline_m")),
                  "; ".join(r["failures"])[:90]]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


# an option value that begins with "-" and a digit or a point: a NED step such as "-3,2,-4" (argparse takes any other
# token that starts with "-" and is not a plain negative number for an option, and stops with "expected one argument")
_DASH_VALUE = re.compile(r"^-[0-9.]")
_VALUE_OPTIONS = ("--steps", "--autopilots", "--outputs", "--conditions", "--max-settling-ratio", "--jobs", "--out",
                  "--json")


def join_dash_values(argv) -> list:
    """argv with "--steps -3,2,-4" (an option of _VALUE_OPTIONS followed by a value that begins with "-" and a digit
    or ".") written as "--steps=-3,2,-4", which argparse reads; everything else as given (a following "--option"
    stays an option, so a missing value is still argparse's clear error)."""
    out, it = [], iter(argv)
    for tok in it:
        if tok in _VALUE_OPTIONS:
            nxt = next(it, None)
            if nxt is not None and _DASH_VALUE.match(nxt):
                out.append(f"{tok}={nxt}")
                continue
            out.append(tok)
            if nxt is not None:
                out.append(nxt)
            continue
        out.append(tok)
    return out


def parse_args(argv=None) -> argparse.Namespace:
    """The command line (sys.argv[1:] when argv is None); a first step that begins with "-" needs no "="
    (join_dash_values). A step that is not N,E,D[@YAW] is argparse's clear error (exit 2), before anything flies."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--autopilots", default="px4,ardupilot")
    p.add_argument("--outputs", default="attitude,rates")
    p.add_argument("--steps", default=";".join(fm.STEPS_NED), help="';'-separated N,E,D[@YAW] (NED)")
    p.add_argument("--conditions", default=DEFAULT_CONDITIONS)
    p.add_argument("--vehicle-arg", action="append", default=[], help="extra sim-vehicle argument (repeatable)")
    p.add_argument("--fly-arg", action="append", default=[], help="extra quadlink fly argument (repeatable)")
    p.add_argument("--max-settling-ratio", type=float, default=1.6)
    p.add_argument("--jobs", type=int, default=1, help="lockstep cases in parallel (real-time ones run alone)")
    p.add_argument("--out", default=None, help="directory for the flights' reports (default: a temp dir)")
    p.add_argument("--json", default=None, help="also write the rows as JSON here")
    a = p.parse_args(join_dash_values(sys.argv[1:] if argv is None else argv))
    for step in a.steps.split(";"):
        try:
            ned, yaw = fm.parse_step(step)
        except ValueError as e:
            p.error(f"--steps: {e}" if "expected" in str(e) else f"--steps: step {step!r}: expected N,E,D[@YAW] ({e})")
        if not all(math.isfinite(v) for v in (*ned, 0.0 if yaw is None else yaw)):
            p.error(f"--steps: step {step!r}: every number must be finite")
    for cond in a.conditions.split(","):
        try:
            fm.slow_link(cond)
        except ValueError as e:
            p.error(f"--conditions: {e}")
    return a


def main(argv=None) -> int:
    a = parse_args(argv)
    cases = [fm.Case(ap, o, s, c, tuple(a.vehicle_arg), tuple(a.fly_arg))
             for ap in a.autopilots.split(",") for o in a.outputs.split(",") for s in a.steps.split(";")
             for c in a.conditions.split(",")]
    out = Path(a.out) if a.out else fm.tmpdir()
    print(f"{len(cases)} cases -> {out}", file=sys.stderr)

    loads = {}                  # the 1-min load average when each case ended (real-time figures depend on it)

    def progress(o):
        loads[o.case.name] = os.getloadavg()[0]
        print(f"  {'ok ' if o.ok else 'NO '} {o.case.name} ({o.wall_s:.0f} s, load {loads[o.case.name]:.1f}) "
              f"{'; '.join(o.failures)[:120]}", file=sys.stderr, flush=True)

    results = fm.run_all(cases, out, jobs=a.jobs, progress=progress, max_settling_ratio=a.max_settling_ratio)
    rows = []
    for o in results:           # judged by run_all with the same criteria as the progress lines
        rows.append(dict(fm.row(o), load_1min=loads.get(o.case.name)))
    print(table(rows))
    n_ok = sum(r["ok"] for r in rows)
    print(f"\n{n_ok} of {len(rows)} cases pass")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
