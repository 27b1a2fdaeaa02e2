"""`quadlink tune`: search the SMC, position-loop and reference gains (incl. the reference envelope:
envelope_fraction, accel_max_z_down_m_s2, jerk_filter_s) toward the time-optimal bound.

    quadlink tune [--objective settling] [--max-overshoot 1] [--max-overshoot-set PCT] [--runs N] [--population P] [--generations G]
                  [--vary mass=0.3,inertia=0.3] [--wind 3,1] [--switch sat|tanh|sign] [--gains START]
                  [--validate-runs V] [--executor SPEC] [--seed S] [--sigma S] [--out DIR]
                  [--targets "X,Y,Z;X,Y,Z;..."] [--max-overshoot-targets PCT]

Minimises the worst settling time / bang-bang bound over a Monte Carlo set of N vehicles (vehicle 0 is
the nominal airframe in calm air, T/W ~ 2; the others are perturbed and in wind, flown by the nominal
controller), subject to every vehicle converging and every overshoot <= --max-overshoot % (quadlink.studies.tuning).
--targets adds the nominal vehicle, calm, once to each further step: they must converge with overshoot
<= --max-overshoot-targets % on every moving axis and enter the objective (population: their mean settling / own
bound / 2.0), so the gains are not tuned for the [10,10,10] step alone.
Then checks the result independently: the nominal step with the scalar loop (quadlink.sim.closedloop), printed as
tuned vs paper gains vs the bang-bang bound per axis with chattering figures, and a fresh Monte Carlo
validation set (another seed). Writes DIR/gains.toml (usable as `quadlink simulate --gains DIR/gains.toml`)
and DIR/tune.json.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from quadlink.analysis import bangbang
from quadlink.analysis import metrics
from quadlink.sim.batch import AXES
from quadlink.studies.montecarlo import Scenario
from quadlink.cli.main import CliError, output_dir
from quadlink.studies.executor import SPEC_HELP, ExecutorError, Progress, make_executor
from quadlink.core.params import Gains, load_airframe, load_gains
from quadlink.sim.closedloop import simulate
from quadlink.studies.tuning import (CRITERIA_QUANTILE, OBJECTIVES, POPULATION_QUANTILE, TuneSet, _value, cem, criteria,
                                     gains_of, gains_toml, space_for)
from quadlink.control.laws import LAW_HELP, LAW_NAMES
from quadlink.control.registry import SELECTABLE, flown_gains
from quadlink.cli.montecarlo import (MAX_DURATION_S, MAX_RUNS, MAX_SEED, parse_float, parse_int, parse_target,
                                     parse_vary, parse_wind, run_sweep)



# vehicles one generation flies (population x --runs; one batch of numpy arrays, a few KB per vehicle): 10^6 is
# ~4,000x the default 32 x 8 and a few GB
MAX_TUNE_BATCH = 1_000_000
DEFAULT_VARY = "mass=0.3,inertia=0.3,motor_tau=0.02,omega_max=0.1,thrust_gain=0.1"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("tune", help="tune the gains toward the bang-bang bound over a Monte Carlo set",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objective", default="population", metavar="NAME",
                   help="population (default: max(nominal settling/bound / 1.3, the set's settling / nominal bound "
                        "/ 1.6), the issue's goals) | criteria (issue 10's every criterion, worst case: the largest "
                        "of nominal settling/bound/1.3, nominal overshoot/--max-overshoot, the set's p95 settling/"
                        "nominal bound/1.6, overshoot p95/2 %% and max/5 %% (--max-overshoot-set), the --targets' "
                        "overshoot/2 %% (--max-overshoot-targets)) | settling (worst settling/own bound over the set) "
                        "| nominal-settling (vehicle 0 only)")
    p.add_argument("--quantile", default=None, metavar="Q",
                   help="objectives population, criteria: the set's quantile of settling / nominal bound (default "
                        "0.9; criteria 0.95)")
    p.add_argument("--max-overshoot", default="1", metavar="PCT", help="overshoot bound [%%] (default 1)")
    p.add_argument("--max-overshoot-set", default=None, metavar="PCT",
                   help="overshoot bound [%%] for the perturbed vehicles of the set (default: --max-overshoot)")
    p.add_argument("--runs", default="8", metavar="N", help="vehicles in the tuning set (default 8)")
    p.add_argument("--population", default="32", metavar="P", help="candidates per generation (default 32)")
    p.add_argument("--generations", default="20", metavar="G", help="generations (default 20)")
    p.add_argument("--vary", default=DEFAULT_VARY, metavar="K=F,...",
                   help=f"variation of the tuning set (default {DEFAULT_VARY}; see montecarlo)")
    p.add_argument("--law", default=None, metavar="NAME",
                   help=f"sliding law to tune (default: the --start file's): {LAW_HELP}")
    p.add_argument("--wind", default="3,1", metavar="MEAN,GUST", help="wind of the tuning set (default 3,1)")
    p.add_argument("--drag", default=None, metavar="N_S_M", help="linear drag for the wind (default as montecarlo)")
    p.add_argument("--switch", default="sat", metavar="FN", help="switching function sat|tanh|sign (default sat)")
    p.add_argument("--gains", default=None, metavar="FILE|NAME",
                   help="reference gains compared against (default: paper; bundled: paper, tuned, robust)")
    p.add_argument("--start", default=None, metavar="FILE|NAME",
                   help="starting point of the search (default: --gains)")
    p.add_argument("--controller", default="smc", choices=SELECTABLE,
                   help="controller tuned: smc (default; pid is refused: the search space is the SMC's gains)")
    p.add_argument("--airframe", default=None, metavar="FILE", help="nominal airframe (default: OS4)")
    p.add_argument("--target", nargs=3, default=("10", "10", "10"), metavar=("X", "Y", "Z"),
                   help="step target [m], paper frame (z up)")
    p.add_argument("--targets", default=None, metavar="X,Y,Z;...",
                   help="more steps [m], paper frame, flown by the nominal vehicle, e.g. \"5,5,0;-3,-3,-3\"")
    p.add_argument("--max-overshoot-targets", default=None, metavar="PCT",
                   help="overshoot bound [%%] on the --targets steps (default: --max-overshoot)")
    p.add_argument("--duration", default="8", metavar="S", help="simulated seconds per candidate run (default 8)")
    p.add_argument("--validate-runs", default="200", metavar="V",
                   help="fresh Monte Carlo runs to validate tuned and paper gains (default 200; 0 = skip)")
    p.add_argument("--sigma", default="0.6", metavar="S",
                   help="initial spread of the search in log units (default 0.6; ~0.2 to refine a good start)")
    p.add_argument("--seed", default="0", metavar="S", help="seed of the tuning set and the search")
    p.add_argument("--executor", default="local", metavar="SPEC", help=f"{SPEC_HELP} (default local)")
    p.add_argument("--out", default="out/tune", metavar="DIR", help="writes gains.toml and tune.json here")
    p.add_argument("--quiet", action="store_true", help="no per-generation lines")
    p.set_defaults(run=run)


def parse_targets(text: str | None) -> tuple:
    """'X,Y,Z;X,Y,Z' -> ((x, y, z), ...); one-line CliError naming the bad entry."""
    if text is None:
        return ()
    out = []
    for item in text.split(";"):
        if not item.strip():
            continue
        parts = item.split(",")
        try:
            t = tuple(float(v) for v in parts)
        except ValueError:
            t = ()
        if len(t) != 3 or not all(math.isfinite(c) for c in t) or not any(t):
            raise CliError(f"--targets {item.strip()!r}: must be X,Y,Z (three finite numbers [m], not all 0)")
        out.append(t)
    if not out:
        raise CliError(f"--targets {text!r}: no target given")
    return tuple(out)


def _num(v):
    return None if v is None or not math.isfinite(float(v)) else float(v)


def _validate(sc: Scenario, gains, runs: int, executor) -> dict:
    import dataclasses
    r = run_sweep(dataclasses.replace(sc, gains=gains), runs, executor, progress=False)
    tilt = gains.tilt_max_deg
    out = {"runs": runs, "convergence_rate": float(r["converged"].mean()), "diverged": int(r["diverged"].sum())}
    for a in AXES:
        s = r[f"{a}_settling_time_s"]
        o = r[f"{a}_overshoot_pct"]
        # each run's own bound (its mass and thrust)
        bnd = np.array([bangbang.bounds(dataclasses.replace(sc.airframe, mass_kg=float(m), omega_max_rad_s=float(w),
                                                            thrust_coeff_N_s2=float(b)),
                                        tilt, sc.target)[a]["settling_time_s"]
                        for m, w, b in zip(r["mass_kg"], r["omega_max_rad_s"], r["thrust_coeff_N_s2"])])
        nominal_bound = bangbang.bounds(sc.airframe, tilt, sc.target)[a]["settling_time_s"]
        s_all = np.where(np.isfinite(s), s, np.inf)
        ratio = s / bnd
        fin = ratio[np.isfinite(ratio)]
        out[a] = {"settling_p50_s": _num(np.nanmedian(s)) if np.isfinite(s).any() else None,
                  "settling_max_s": _num(np.nanmax(s)) if np.isfinite(s).any() else None,
                  "ratio_p50": _num(np.median(fin)) if fin.size else None,
                  "ratio_p95": _num(np.percentile(fin, 95)) if fin.size else None,
                  "ratio_max": _num(fin.max()) if fin.size else None,
                  "overshoot_max_pct": _num(np.nanmax(o)) if np.isfinite(o).any() else None,
                  "overshoot_p95_pct": _num(np.nanpercentile(o, 95)) if np.isfinite(o).any() else None,
                  "nominal_ratio_p95": _num(np.percentile(s_all, 95) / nominal_bound),
                  "never_settled": int((~np.isfinite(s)).sum())}
    return out


def _chatter_table(m_by: dict) -> str:
    names = ("s2_roll", "s4_pitch", "s8_z", "s_x", "s_y")
    lines = ["chattering (nominal step, 20 s)   " + " ".join(f"{n:>9}" for n in names)
             + "  " + " ".join(f"{u:>10}" for u in ("dU1/dt", "dU2/dt", "dU3/dt", "dU4/dt"))]
    lines.append("  [sign flips/s | RMS N/s, N m/s]")
    for label, m in m_by.items():
        ch = m["chattering"]
        lines.append(f"  {label:<30}  " + " ".join(f"{ch['sign_flips_per_s'][n]:>9.1f}" for n in names) + "  "
                     + " ".join(f"{ch['rms_dU_dt'][u]:>10.3f}" for u in ("U1", "U2", "U3", "U4")))
    return "\n".join(lines)


def run(args) -> int:
    controller = getattr(args, "controller", "smc")
    if not isinstance(flown_gains(controller), Gains):      # the search space (studies/tuning.py) is Gains'
        raise CliError(f"--controller {controller!r}: the tuner searches the SMC's gains (quadlink.core.params."
                       f"Gains); {controller} flies {type(flown_gains(controller)).__name__} and is not tuned here")
    if args.objective not in OBJECTIVES:
        raise CliError(f"--objective {args.objective!r}: must be one of {', '.join(OBJECTIVES)}")
    if args.switch not in ("sat", "tanh", "sign"):
        raise CliError(f"--switch {args.switch!r}: must be sat, tanh or sign")
    max_os = parse_float("--max-overshoot", args.max_overshoot, 0.0)
    max_os_set = None if args.max_overshoot_set is None else parse_float("--max-overshoot-set",
                                                                          args.max_overshoot_set, 0.0)
    max_os_tg = None if args.max_overshoot_targets is None else parse_float("--max-overshoot-targets",
                                                                            args.max_overshoot_targets, 0.0)
    targets = parse_targets(args.targets)
    # every candidate of every generation flies the whole tuning set: population x runs vehicles per generation
    # (the defaults 32 x 8); the bounds keep one generation's batch in memory (MAX_TUNE_BATCH vehicles)
    m = parse_int("--runs", args.runs, 1, MAX_TUNE_BATCH // 4)
    pop = parse_int("--population", args.population, 4, MAX_TUNE_BATCH // m)
    gens = parse_int("--generations", args.generations, 1, 100_000)
    vruns = parse_int("--validate-runs", args.validate_runs, 0, MAX_RUNS)
    seed = parse_int("--seed", args.seed, 0, MAX_SEED)
    sigma0 = parse_float("--sigma", args.sigma, 0.0, strict=True)
    quantile = (CRITERIA_QUANTILE if args.objective == "criteria" else POPULATION_QUANTILE) if args.quantile is None \
        else parse_float("--quantile", args.quantile, 0.0)
    if not 0.0 < quantile <= 1.0:
        raise CliError(f"--quantile {args.quantile!r}: must be in (0, 1]")
    duration = parse_float("--duration", args.duration, 0.0, strict=True, hi=MAX_DURATION_S)
    if duration <= 1.0:
        raise CliError(f"--duration {args.duration!r}: must be > 1 s (a run converges only if settled 1 s before the end)")
    af = load_airframe(args.airframe)
    paper = load_gains(args.gains)
    start = (load_gains(args.start) if args.start else paper).replace(function=args.switch)
    if args.law is not None:
        if args.law not in LAW_NAMES:
            raise CliError(f"--law {args.law!r}: must be one of {', '.join(LAW_NAMES)}")
        start = start.replace(law=args.law)
    space = space_for(start.law)
    mean, gust = parse_wind(args.wind)
    sc = Scenario(airframe=af, gains=start, vary=parse_vary(args.vary), wind_mean_m_s=mean, wind_gust_m_s=gust,
                  drag_N_s_m=None if args.drag is None else parse_float("--drag", args.drag, 0.0),
                  target=parse_target("--target", args.target), duration_s=duration, seed=seed)
    sc.check()
    try:
        executor = make_executor(args.executor)
    except ExecutorError as e:
        raise CliError(str(e)) from None
    out = output_dir("--out", args.out)
    t0 = time.perf_counter()

    bar = Progress(gens, "tune", unit="generations", enabled=not args.quiet)   # a line a second between generations

    def show(rec):
        bar.done += 1                      # the generation line below is the update; the bar only ticks
        if not args.quiet:
            print(f"tune: generation {rec['generation'] + 1}/{gens}: best score {rec['best_score']:.3f} "
                  f"(this generation {rec['gen_best']:.3f}, {rec['feasible']}/{rec['population']} feasible), "
                  f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)

    with executor:
        print(f"tune: {pop} candidates x {m} vehicles (+ {len(targets)} targets) x {gens} generations on {executor.describe()}; starting from "
              f"{args.start or args.gains or 'the paper'} gains, law {start.law}, switch {start.function}",
              file=sys.stderr)
        tset = TuneSet(sc, m, targets)
        with bar:
            best = cem(executor, tset, start, population=pop, generations=gens, max_overshoot_pct=max_os,
                       duration_s=duration, seed=seed, on_generation=show, objective=args.objective, sigma0=sigma0,
                       max_overshoot_set_pct=max_os_set, space=space, quantile=quantile,
                       max_overshoot_targets_pct=max_os_tg)
        tuned = gains_of(start, best["theta"], space)
        t_search = time.perf_counter() - t0
        vsc = Scenario(airframe=af, gains=tuned, vary=sc.vary, wind_mean_m_s=mean, wind_gust_m_s=gust,
                       drag_N_s_m=sc.drag_N_s_m, target=sc.target, duration_s=max(duration, 10.0),
                       seed=seed + 1000)
        validation = {}
        if vruns:
            validation = {"tuned": _validate(vsc, tuned, vruns, executor),
                          "paper": _validate(vsc, paper, vruns, executor)}

    # independent check on the nominal vehicle with the scalar loop
    target = sc.target
    bound = bangbang.bounds(af, paper.tilt_max_deg, target)
    m_paper = metrics.sim_metrics(simulate(af, paper, target, 20.0))
    m_tuned = metrics.sim_metrics(simulate(af, tuned, target, 20.0))
    print(metrics.format_table({"paper": m_paper, "tuned": m_tuned, "bang-bang": bound},
                               title=f"nominal step {list(target)} m, OS4 T/W {af.thrust_to_weight:.2f} "
                                     "(quadlink.sim.closedloop, 20 s)"))
    ratios = {}
    for a in AXES:
        b = bound[a]["settling_time_s"]
        ratios[a] = {k: (None if mm[a]["settling_time_s"] is None or not b else mm[a]["settling_time_s"] / b)
                     for k, mm in (("paper", m_paper), ("tuned", m_tuned))}
    print("settling / bang-bang bound:  " + "   ".join(
        f"{a.upper()} paper {_fmt(ratios[a]['paper'])}x tuned {_fmt(ratios[a]['tuned'])}x" for a in AXES))
    print(_chatter_table({f"paper ({paper.function})": m_paper, f"tuned ({tuned.function})": m_tuned}))
    print("gains                        paper        tuned")
    for name, flds, _, _ in space:
        print(f"  {flds[0]:<26} {_value(paper, flds[0]):>9.4g}  {_value(tuned, flds[0]):>11.4g}"
              + ("" if len(flds) == 1 else f"   (also {', '.join(flds[1:])})"))
    print(f"  {'function':<26} {paper.function:>9}  {tuned.function:>11}")
    print(f"  {'law':<26} {paper.law:>9}  {tuned.law:>11}")
    if targets:
        print("tuning targets (nominal vehicle), worst overshoot over moving axes: " + ", ".join(
            f"({','.join(f'{c:g}' for c in t)}) {np.nanmax(o):.2f} %" for t, o in zip(targets, best["overshoot"][m:])))
    crit = {}
    if args.objective == "criteria":     # the best candidate's terms, each a ratio to its limit (1.0 = on it)
        ev1 = {k: best[k][None] for k in ("settling", "overshoot", "converged")}
        terms = criteria(ev1, best["bounds"], m, tset.moving(), max_os, max_os_set, max_os_tg, quantile)
        crit = {k: [_num(x) for x in v[0]] for k, v in terms.items()}
        print("criteria (ratio to the limit per axis; the score is the largest): " + "; ".join(
            f"{k} " + "/".join(_fmt(x, "{:.3f}") for x in v) for k, v in crit.items()))
    if validation:
        print(f"validation: {vruns} fresh runs (seed {vsc.seed}), vary {dict(sc.vary)}, wind {mean:g},{gust:g} m/s:")
        for k in ("paper", "tuned"):
            v = validation[k]
            print(f"  {k:<6} converged {100 * v['convergence_rate']:.1f} %; " + "; ".join(
                f"{a.upper()} settling/bound p50 {_fmt(v[a]['ratio_p50'])} max {_fmt(v[a]['ratio_max'])}, "
                f"settling/nominal bound p95 {_fmt(v[a]['nominal_ratio_p95'])}, "
                f"overshoot p95 {_fmt(v[a]['overshoot_p95_pct'])} max {_fmt(v[a]['overshoot_max_pct'])} %"
                for a in AXES) + f"; diverged {v['diverged']}")
    out.mkdir(parents=True, exist_ok=True)
    targets_text = "" if not targets else (
        f"{len(targets)} more targets (max overshoot {max_os if max_os_tg is None else max_os_tg:g} %): "
        + ";".join(",".join(f"{c:g}" for c in t) for t in targets) + ", ")
    header = (f"Tuned by `quadlink tune` (objective {args.objective}, quantile {quantile:g}, "
              f"max overshoot {max_os:g} %, {m} vehicles, "
              + targets_text +
              f"vary {dict(sc.vary)}, wind {mean:g},{gust:g} m/s, seed {seed}).\n"
              f"Nominal settling / bang-bang bound: " + ", ".join(
                  f"{a} {_fmt(ratios[a]['tuned'])}" for a in AXES) + "\n"
              f"Use: quadlink simulate --gains {out / 'gains.toml'}")
    (out / "gains.toml").write_text(gains_toml(tuned, header))
    report = {"objective": args.objective, "quantile": quantile,
              "max_overshoot_pct": max_os, "max_overshoot_set_pct": max_os_set, "tuning_set_vehicles": m,
              "targets": [list(t) for t in targets], "max_overshoot_targets_pct": max_os_tg,
              "population": pop, "generations": gens, "seed": seed, "sigma0": sigma0, "vary": dict(sc.vary),
              "wind_mean_m_s": mean, "wind_gust_m_s": gust, "drag_N_s_m": sc.drag, "switch": args.switch,
              "search_wall_s": t_search, "vehicle_steps": best["vehicle_steps"],
              "best": {"score": best["score"], "feasible": best["feasible"], "worst_ratio": best["worst_ratio"],
                       "generation": best["generation"],
                       "set_converged": [bool(c) for c in best["converged"]],
                       "set_overshoot_max_pct": _num(np.nanmax(best["overshoot"][:m])),
                       "targets_overshoot_max_pct": [_num(np.nanmax(o)) for o in best["overshoot"][m:]]},
              "history": best["history"], "bang_bang": {a: bound[a] for a in AXES},
              "nominal": {"paper": {a: m_paper[a] for a in AXES}, "tuned": {a: m_tuned[a] for a in AXES},
                          "ratio": ratios, "chattering": {"paper": m_paper["chattering"],
                                                          "tuned": m_tuned["chattering"]}},
              "validation": validation, "criteria": crit,
              "law": tuned.law,
              "gains": {"paper": {n: _value(paper, f[0]) for n, f, _, _ in space},
                        "tuned": {n: _value(tuned, f[0]) for n, f, _, _ in space}}}
    (out / "tune.json").write_text(json.dumps(report, indent=1, default=float))
    print(f"wrote {out / 'gains.toml'} and {out / 'tune.json'} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _fmt(v, f="{:.2f}"):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f.format(v)
