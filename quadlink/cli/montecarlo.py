"""`quadlink montecarlo`: robustness of the SMC over perturbed vehicles, on the batch engine.

    quadlink montecarlo --runs N [--vary mass=0.2,inertia=0.3,omega_max=0.1,motor_tau=0.02]
                        [--wind MEAN,GUST] [--drag N_S_M] [--seed S] [--gains FILE|NAME] [--law NAME]
                        [--airframe FILE]
                        [--target X Y Z] [--duration S] [--executor serial|local|local:N|dask://HOST:PORT]
                        [--out DIR]

Every vehicle flies the step from rest with the controller tuned for (and believing) the nominal
airframe; its own mass, inertias, rotor limit, motor lag and wind are drawn per run (docs/batch.md).
Run i depends only on (seed, i), so results do not depend on the executor or the chunking.
Writes DIR/summary.json (distributions, convergence rate, worst cases with their parameters),
DIR/histograms.png and DIR/runs.npz (every run's parameters and metrics).
"""
from __future__ import annotations

import json
import math
import sys
import time

import numpy as np

from quadlink.analysis import bangbang
from quadlink.analysis.jsonsafe import finite_or_null
from quadlink.sim.batch import AXES
from quadlink.studies.montecarlo import (VARY_KEYS, Scenario, chunks, histograms, merge, run_chunk, summarize)
from quadlink.cli.main import CliError, output_dir
from quadlink.control.laws import LAW_HELP, LAW_NAMES
from quadlink.studies.executor import SPEC_HELP, ExecutorError, Progress, make_executor
from quadlink.core.params import load_airframe, load_gains, to_mapping
from quadlink.control.registry import SELECTABLE, flown_gains


DEFAULT_GAINS = "robust"          # quadlink/gains/robust.toml (docs/batch.md)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("montecarlo", help="robustness Monte Carlo over perturbed vehicles (batch engine)",
                              description=__doc__, formatter_class=_raw())
    p.add_argument("--runs", default="1000", metavar="N", help="number of vehicles (default 1000)")
    p.add_argument("--vary", default="", metavar="K=F,...",
                   help=f"per-run variation, keys {', '.join(VARY_KEYS)}: fractions (+-F uniform) for mass, "
                        "inertia, omega_max; seconds (U(0,F) added) for motor_tau. Default: none")
    p.add_argument("--wind", default="", metavar="MEAN,GUST", help="mean wind and gust RMS [m/s] (default 0,0)")
    p.add_argument("--drag", default=None, metavar="N_S_M",
                   help="linear drag [N s/m] the wind acts through (default: the airframe's, or 0.15 with --wind "
                        "when the airframe has none)")
    p.add_argument("--seed", default="0", metavar="S", help="random seed (default 0)")
    p.add_argument("--gains", default=DEFAULT_GAINS, metavar="FILE|NAME",
                   help=f"gains TOML or a bundled set by name: paper, tuned, robust (default {DEFAULT_GAINS}: the "
                        "most robust law, tuned for the population)")
    p.add_argument("--law", default=None, metavar="NAME", help=f"sliding law (default: the gains file's): {LAW_HELP}")
    p.add_argument("--controller", default="smc", choices=SELECTABLE,
                   help="controller flown: smc (default, --gains/--law) or pid (PX4-style cascade, PX4 defaults)")
    p.add_argument("--airframe", default=None, metavar="FILE", help="nominal airframe TOML (default: OS4)")
    p.add_argument("--target", nargs=3, default=("10", "10", "10"), metavar=("X", "Y", "Z"),
                   help="step target, paper frame [m] (default 10 10 10)")
    p.add_argument("--duration", default="15", metavar="S", help="simulated seconds per run (default 15)")
    p.add_argument("--hold", default="1", metavar="S",
                   help="a run converges if it settled (2 %% band) at least S seconds before the end (default 1)")
    p.add_argument("--executor", default="local", metavar="SPEC", help=f"{SPEC_HELP} (default local)")
    p.add_argument("--out", default="out/montecarlo", metavar="DIR", help="output directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def _raw():
    import argparse
    return argparse.RawDescriptionHelpFormatter


# --- argument parsing: one-line errors naming the value ----------------------------------------------------
# --runs (montecarlo, tune's --validate-runs): each run keeps ~260 bytes of results (runs.npz: 34 per-run columns),
# twice that while the chunks are merged, and costs ~3,750 vehicle steps (15 s at 250 Hz; ~140,000 steps/s on one
# core): 10 million runs are ~5 GB and ~3 CPU-days, 10x the 10^6 of docs/batch.md; 1e9 would be 500 GB
MAX_RUNS = 10_000_000
MAX_SEED = 2 ** 63 - 1          # numpy's SeedSequence takes any integer; this one still prints and stores as int64


def parse_int(name, text, lo=None, hi=None):
    """An integer option; integral float notation is accepted (--runs 1e6), anything else named in one line."""
    rng = (f" in {lo}..{hi:,}" if hi is not None else f" >= {lo}") if lo is not None else ""
    s = str(text).strip()
    try:
        v = int(s, 10)
    except ValueError:
        try:
            f = float(s)
        except ValueError:
            f = math.nan
        if not (math.isfinite(f) and f == int(f)):
            raise CliError(f"{name} {text!r}: must be an integer{rng}") from None
        v = int(f)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise CliError(f"{name} {text!r}: must be an integer{rng}" +
                       (" (memory and time: ~260 bytes and ~3,750 vehicle steps per run)"
                        if hi == MAX_RUNS and v > hi else ""))
    return v


MAX_DURATION_S = 3600.0         # simulated seconds per run: an hour at 250 Hz is 900,000 ticks per vehicle
MAX_WIND_M_S = 100.0            # --wind MEAN (GUST <= half of it)
MAX_ABS_TARGET_M = 10_000.0     # as sim_vehicle's setpoints (10 km): beyond it the step overflows the float math


def parse_float(name, text, lo=None, strict=False, hi=None):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise CliError(f"{name} {text!r}: must be a number") from None
    if not math.isfinite(v) or (lo is not None and (v <= lo if strict else v < lo)):
        raise CliError(f"{name} {text!r}: must be a finite number {'>' if strict else '>='} {lo}")
    if hi is not None and v > hi:
        raise CliError(f"{name} {text!r}: must be <= {hi:g}")
    return v


def parse_target(name, values) -> tuple:
    out = tuple(parse_float(name, v) for v in values)
    if max(abs(v) for v in out) > MAX_ABS_TARGET_M:
        raise CliError(f"{name} {' '.join(map(str, values))!r}: each coordinate must be within "
                       f"+-{MAX_ABS_TARGET_M:g} m")
    return out


def parse_vary(text: str) -> tuple:
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, sep, val = part.partition("=")
        key = key.strip()
        if not sep:
            raise CliError(f"--vary {part!r}: expected KEY=VALUE, e.g. mass=0.2")
        if key not in VARY_KEYS:
            raise CliError(f"--vary {part!r}: unknown parameter {key!r} (choose from {', '.join(VARY_KEYS)})")
        v = parse_float(f"--vary {key}=", val, 0.0)
        if key != "motor_tau" and v >= 1.0:
            raise CliError(f"--vary {part!r}: a fraction must be in [0, 1)")
        out[key] = v
    return tuple(out.items())


def parse_wind(text: str) -> tuple:
    if not text:
        return 0.0, 0.0
    parts = text.split(",")
    if len(parts) != 2:
        raise CliError(f"--wind {text!r}: expected MEAN,GUST in m/s, e.g. 3,1")
    # a hurricane's sustained wind is ~70 m/s (category 5); no multirotor flies in it. Before: 1e308 ran, with
    # 2e308 m/s in the run lines and NaN states
    return (parse_float("--wind MEAN", parts[0], 0.0, hi=MAX_WIND_M_S),
            parse_float("--wind GUST", parts[1], 0.0, hi=MAX_WIND_M_S / 2))


def scenario_from_args(args) -> Scenario:
    af = load_airframe(args.airframe)
    gains = load_gains(args.gains)
    law = getattr(args, "law", None)
    if law is not None:
        if law not in LAW_NAMES:
            raise CliError(f"--law {law!r}: must be one of {', '.join(LAW_NAMES)}")
        gains = gains.replace(law=law)
    mean, gust = parse_wind(args.wind)
    drag = None if args.drag is None else parse_float("--drag", args.drag, 0.0)
    sc = Scenario(airframe=af, gains=gains, vary=parse_vary(args.vary), wind_mean_m_s=mean, wind_gust_m_s=gust,
                  drag_N_s_m=drag, target=parse_target("--target", args.target),
                  duration_s=parse_float("--duration", args.duration, 0.0, strict=True, hi=MAX_DURATION_S),
                  seed=parse_int("--seed", args.seed, 0, MAX_SEED), hold_s=parse_float("--hold", args.hold, 0.0),
                  controller=getattr(args, "controller", "smc"))
    if sc.hold_s >= sc.duration_s:
        raise CliError(f"--hold {args.hold!r}: must be shorter than --duration {args.duration}")
    if (mean or gust) and sc.drag == 0.0:
        raise CliError(f"--wind {args.wind!r} has no effect with --drag 0 (wind acts through the linear drag)")
    sc.check()
    return sc


def run_sweep(sc: Scenario, runs: int, executor, progress: bool = True, label: str = "montecarlo") -> dict:
    """Run the sweep through the executor; returns the merged per-run arrays."""
    items = [(sc, a, b) for a, b in chunks(runs, executor.workers)]
    bar = Progress(runs, label, enabled=progress)
    parts = []
    for _, part in executor.imap_unordered(run_chunk, items):
        parts.append(part)
        bar.update(part["index"].size)
    return merge(parts)


def _fmt(v, f="{:.2f}"):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f.format(v)


def report_text(summary: dict, bound: dict) -> str:
    lines = [f"runs {summary['runs']}, converged {summary['converged']} "
             f"({100 * summary['convergence_rate']:.1f} %), diverged {summary['diverged']}"]
    lines.append("axis  metric             p5      p50     p95     max    (never)  bang-bang")
    for a in AXES:
        for m, label in (("rise_time_s", "rise [s]"), ("overshoot_pct", "overshoot [%]"),
                         ("settling_time_s", "settling [s]")):
            st = summary[a][m]
            bb = bound[a].get(m)
            lines.append(f"{a.upper():<5} {label:<15} " + " ".join(_fmt(st.get(k)).rjust(7) for k in
                                                                    ("p5", "p50", "p95", "max"))
                         + f"  {st['missing']:>7}  {_fmt(bb):>9}")
    lines.append("worst settling per axis (run: settling, mass, T/W, wind):")
    for a in AXES:
        for rec in summary["worst_cases"][f"{a}_settling"][:3]:
            p = rec["params"]
            s = rec["metrics"][a]["settling_time_s"]
            lines.append(f"  {a.upper()} run {rec['run']}: {_fmt(s)} s, m={p['mass_kg']:.3f} kg, "
                         f"T/W={p['thrust_to_weight']:.2f}, wind=({p['wind_x_m_s']:.1f}, {p['wind_y_m_s']:.1f}) m/s"
                         + ("" if rec["converged"] else "  NOT CONVERGED"))
    return "\n".join(lines)


def run(args) -> int:
    runs = parse_int("--runs", args.runs, 1, MAX_RUNS)
    sc = scenario_from_args(args)
    out = output_dir("--out", args.out)
    try:
        executor = make_executor(args.executor)
    except ExecutorError as e:
        raise CliError(str(e)) from None
    flown = flown_gains(sc.controller, sc.gains)       # what the chosen controller uses (the PID: its own)
    own = flown is sc.gains
    t0 = time.perf_counter()
    with executor:
        print(f"montecarlo: {runs} runs on {executor.describe()}, seed {sc.seed}, controller {sc.controller}"
              + (f", gains {args.gains}, law {sc.gains.law}" if own else f", {type(flown).__name__} defaults"),
              file=sys.stderr)
        r = run_sweep(sc, runs, executor, progress=not args.no_progress)
    wall = time.perf_counter() - t0
    summary = summarize(r)
    bound = bangbang.bounds(sc.airframe, flown.tilt_max_deg, sc.target)     # under the flown tilt limit
    summary["bang_bang_nominal"] = {a: bound[a] for a in AXES}
    summary["scenario"] = {"vary": dict(sc.vary), "wind_mean_m_s": sc.wind_mean_m_s,
                           "wind_gust_m_s": sc.wind_gust_m_s, "drag_N_s_m": sc.drag, "seed": sc.seed,
                           "target": list(sc.target), "duration_s": sc.duration_s, "hold_s": sc.hold_s,
                           "rate_hz": sc.rate_hz, "physics_hz": sc.physics_hz,
                           "airframe": to_mapping(sc.airframe), "gains": _gains_doc(flown),
                           "gains_type": type(flown).__name__, "gains_file": args.gains if own else None,
                           "law": getattr(flown, "law", None), "airframe_file": args.airframe,
                           "controller": sc.controller}
    summary["executor"] = executor.describe()
    summary["wall_s"] = wall
    summary["vehicle_steps"] = r["_vehicle_steps"]
    summary["vehicle_steps_per_s_wall"] = r["_vehicle_steps"] / wall if wall > 0 else None
    summary["vehicle_steps_per_s_per_worker"] = r["_vehicle_steps"] / r["_wall_s"] if r["_wall_s"] > 0 else None
    # diverged runs (e.g. --drag 100 --wind 30,10) leave NaN statistics: null in the JSON, not a failure after the sweep
    (out / "summary.json").write_text(json.dumps(finite_or_null(summary), indent=1, allow_nan=False,
                                                 default=_json_default))
    np.savez_compressed(out / "runs.npz", **{k: v for k, v in r.items() if not k.startswith("_")})
    histograms(r, out / "histograms.png",
               f"{runs} runs, vary {dict(sc.vary) or 'none'}, wind {sc.wind_mean_m_s:g},{sc.wind_gust_m_s:g} m/s, "
               f"converged {100 * summary['convergence_rate']:.1f} %")
    print(report_text(summary, bound))
    print(f"{r['_vehicle_steps']:,} vehicle-steps in {wall:.1f} s wall "
          f"({summary['vehicle_steps_per_s_wall']:,.0f}/s); wrote {out}/summary.json, histograms.png, runs.npz")
    return 0


def _gains_doc(gains) -> dict:
    """The flown gains as the summary stores them: Gains by TOML section, another controller's flat."""
    import dataclasses
    if all("section" in f.metadata for f in dataclasses.fields(gains)):
        return to_mapping(gains)
    return dataclasses.asdict(gains)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")
