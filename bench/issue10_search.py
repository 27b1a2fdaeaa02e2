"""Issue 10's whole criterion set as one worst-case score, and a cross-entropy search of the gains against it.

    python bench/issue10_search.py score GAINS [GAINS ...] [--seeds 42,99] [--runs 500] [--random 40 --steps-seed 7]
    python bench/issue10_search.py search [--start robust] [--population 16] [--generations 10] [--sigma 0.08]
                                          [--seeds 42,99] [--runs 500] [--out out/issue10] [--executor local:2]
    python bench/issue10_search.py tail GAINS [--seeds 42,99] [--runs 1000] [--worst 10]

Each candidate flies, in one batch per seed on the batch engine (quadlink.studies.tuning.evaluate, per-vehicle gains):
runs 0..N-1 of the issue's Monte Carlo (`--vary mass=0.3,inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 3,1
--duration 10`, the seed's draws exactly as `quadlink montecarlo` samples them), the nominal [10, 10, 10] step (calm)
and the nominal steps of bench/nominal_steps.py (the 14 fixed + --random N at --steps-seed). The criteria, each as
a ratio to the issue's limit (1.0 = on the limit):

    p95 of settling / nominal bang-bang bound per seed and axis / 1.6   (montecarlo's summary: np.percentile, finite)
    overshoot p95 per seed and axis / 2 %,  overshoot max / 5 %
    nominal [10, 10, 10] settling / its bound per axis / 1.3,  its overshoot / 1 %
    worst overshoot of the nominal steps over their moving axes / 2 %  (R11 failed that with 35 %)

score = the largest ratio (the worst-case form: every criterion must be met, the margin is 1 - score), plus
1000 per run that does not converge. `search` is the cross-entropy method of quadlink.studies.tuning (sample around
the mean in log coordinates, keep the best quarter) over SPACE below, writes every candidate's criteria to
OUT/candidates.jsonl and the best to OUT/best.toml. Screen with --runs 300-500, confirm with --runs 1000 on other
seeds (`score`, or bench/gains_scan.py and `quadlink montecarlo`).
`tail` lists the --worst runs of the overshoot-max tail over the seeds (the vehicle's parameters and wind) and flies each
again with the x/y shaper recorded: "ref" is how far the *raw* x/y reference itself went past the target [% of the
step], i.e. whether the reference planned the overshoot (its braking curve counted on more deceleration than the budget
later gave, PlanarShaper.step's docstring) or the feedback made it (ref 0).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from quadlink.core.params import load_airframe, load_gains
from quadlink.studies.executor import make_executor
from quadlink.studies.montecarlo import Scenario
from quadlink.studies.tuning import TuneSet, evaluate_chunk, gains_of, gains_toml, theta_of

sys.path.insert(0, str(Path(__file__).resolve().parent))
from nominal_steps import STEPS  # noqa: E402

VARY = (("mass", 0.3), ("inertia", 0.3), ("motor_tau", 0.02), ("omega_max", 0.1))
LIMITS = {"mc_settling": 1.6, "mc_overshoot_p95": 2.0, "mc_overshoot_max": 5.0, "nominal_settling": 1.3,
          "nominal_overshoot": 1.0, "steps_overshoot": 2.0}
# (name, Gains fields, low, high): log boxes around robust.toml S6 (the fields docs/history/batch-sessions.md
# "Session 6" and its hand scan T6 moved; the z limits, the x/y loop, the budget fields, the z observer and priority)
SPACE = (
    ("accel_max_z", ("accel_max_z_m_s2",), 7.0, 10.5),
    ("accel_max_z_down", ("accel_max_z_down_m_s2",), 3.8, 6.5),
    ("brake_descent", ("accel_max_z_brake_descent_m_s2",), 3.5, 9.5),
    ("shaper_gain_z", ("shaper_gain_z_1_s",), 6.0, 12.5),
    ("z_lag_priority", ("z_lag_priority_1_s",), 1.0, 25.0),
    ("xy_feedback_delay", ("xy_feedback_delay_s",), 0.05, 0.15),
    ("reserve_tilt", ("reserve_tilt_deg",), 2.5, 7.0),
    ("tilt_z_lead", ("tilt_z_lead_s",), 0.07, 0.25),
    ("alpha_xy", ("alpha_xy_1_s",), 2.0, 3.6),
    ("k_linear_xy", ("k_linear_xy_1_s",), 1.1, 3.2),
    ("accel_max_xy", ("accel_max_xy_m_s2",), 4.2, 7.5),
    ("xy_brake_after_z", ("xy_brake_after_z_fraction",), 0.6, 1.0),
    ("reserve_z", ("reserve_z_m_s2",), 0.2, 1.6),
    ("observer_z", ("observer_z_rad_s",), 8.0, 30.0),
    ("observer_xy", ("observer_xy_rad_s",), 3.5, 9.0),
    ("alpha_z", ("alpha_z_1_s",), 3.0, 8.0),
    ("jerk_filter", ("jerk_filter_s",), 0.08, 0.2),
    # session 7 (REF10, 2a2fa55): the climb's own braking, as a share of the estimated up margin, and the attitude lead
    ("brake_climb", ("accel_max_z_brake_climb_m_s2",), 4.7, 7.5),
    ("brake_climb_share", ("brake_climb_margin_fraction",), 0.3, 0.75),
    ("attitude_lead", ("attitude_lead_s",), 0.01, 0.1),
)


def steps_for(n_random: int, seed: int) -> tuple:
    """bench/nominal_steps.py's steps after [10, 10, 10]: the 13 fixed others + n_random uniform in [-10, 10]^3."""
    rnd = [tuple(float(round(c, 1)) for c in t) for t in np.random.default_rng(seed).uniform(-10, 10, (n_random, 3))]
    return tuple(STEPS[1:]) + tuple(rnd)


def tune_sets(gains, seeds, runs: int, steps: tuple) -> list:
    """One TuneSet per seed: vehicle 0 nominal and calm, runs 0..runs-1 of the seed; the first also flies the steps."""
    af = load_airframe()
    out = []
    for k, s in enumerate(seeds):
        sc = Scenario(airframe=af, gains=gains, vary=VARY, wind_mean_m_s=3.0, wind_gust_m_s=1.0,
                      target=(10.0, 10.0, 10.0), duration_s=10.0, seed=s)
        out.append(TuneSet(sc, runs + 1, steps if k == 0 else ()))
    return out


def criteria(evs: list, sets: list, seeds) -> list:
    """Per candidate: dict of criterion -> ratio to its limit, 'score' (the max) and 'failed' (runs not converged)."""
    p = evs[0]["settling"].shape[0]
    bnd0 = sets[0].bounds()[0]                                      # the nominal vehicle's bounds, x, y, z
    out = [dict() for _ in range(p)]
    for ev, ts, seed in zip(evs, sets, seeds):
        m = ts.m
        for c in range(p):
            d = out[c]
            d["failed"] = d.get("failed", 0) + int((~ev["converged"][c]).sum())
            for a, ax in enumerate("xyz"):
                s = ev["settling"][c, 1:m, a]
                o = ev["overshoot"][c, 1:m, a]
                fin = s[np.isfinite(s)]
                d[f"{seed}.{ax}.p95"] = float(np.percentile(fin, 95) / bnd0[a] / LIMITS["mc_settling"]) if fin.size \
                    else math.inf
                d[f"{seed}.{ax}.os95"] = float(np.nanpercentile(o, 95) / LIMITS["mc_overshoot_p95"])
                d[f"{seed}.{ax}.osmax"] = float(np.nanmax(o) / LIMITS["mc_overshoot_max"])
    ev, ts = evs[0], sets[0]
    bounds, moving = ts.bounds(), ts.moving()
    for c in range(p):
        d = out[c]
        for a, ax in enumerate("xyz"):
            d[f"nominal.{ax}.settling"] = float(ev["settling"][c, 0, a] / bounds[0, a] / LIMITS["nominal_settling"])
            d[f"nominal.{ax}.overshoot"] = float(ev["overshoot"][c, 0, a] / LIMITS["nominal_overshoot"])
        o = np.where(moving[ts.m:], ev["overshoot"][c, ts.m:], -np.inf)
        worst = int(np.argmax(np.nan_to_num(o, nan=np.inf).max(axis=1)))
        d["steps.overshoot"] = float(np.nan_to_num(o.max(), nan=np.inf) / LIMITS["steps_overshoot"])
        d["steps.each"] = [float(x) for x in np.nan_to_num(o.max(axis=1), nan=np.inf) / LIMITS["steps_overshoot"]]
        d["steps.worst"] = list(ts.targets[worst])
        vals = [v for k, v in d.items() if k not in ("failed", "steps.worst", "steps.each")]
        d["score"] = float(np.nan_to_num(max(vals), nan=np.inf)) + 1000.0 * d["failed"]
    return out


def fly(executor, sets, thetas, space) -> list:
    """Every (seed, share of the candidates) as one work item, all through the executor at once."""
    parts = np.array_split(np.arange(thetas.shape[0]), max(1, min(executor.workers, thetas.shape[0])))
    items = [(ts, thetas[idx], 10.0, space) for ts in sets for idx in parts]
    res: list = [None] * len(items)
    for i, r in executor.imap_unordered(evaluate_chunk, items):
        res[i] = r
    k = len(parts)
    return [{key: np.concatenate([r[key] for r in res[j * k:(j + 1) * k]]) for key in res[0] if key != "vehicle_steps"}
            for j in range(len(sets))]


def summary(d: dict) -> str:
    """One line: the score and the criteria within 5 % of the worst, plus the main figures in the issue's units."""
    seeds = sorted({k.split(".")[0] for k in d if k[0].isdigit()}, key=int)
    L = LIMITS
    mc = "; ".join(f"{s}: " + "/".join(f"{d[f'{s}.{a}.p95'] * L['mc_settling']:.3f}" for a in "xyz")
                   + f"x os95 {max(d[f'{s}.{a}.os95'] for a in 'xyz') * L['mc_overshoot_p95']:.2f} max "
                   f"{max(d[f'{s}.{a}.osmax'] for a in 'xyz') * L['mc_overshoot_max']:.2f}%" for s in seeds)
    nom = "/".join(f"{d[f'nominal.{a}.settling'] * L['nominal_settling']:.3f}" for a in "xyz")
    return (f"score {d['score']:.4f} | MC {mc} | [10,10,10] {nom}x os "
            f"{max(d[f'nominal.{a}.overshoot'] for a in 'xyz') * L['nominal_overshoot']:.2f}%"
            f" | steps worst {d['steps.overshoot'] * L['steps_overshoot']:.2f}% at {tuple(d['steps.worst'])}"
            + (f" | FAILED {d['failed']}" if d["failed"] else ""))


def cmd_score(a) -> int:
    steps = steps_for(a.random, a.steps_seed)
    with make_executor(a.executor) as ex:
        for name in a.gains:
            g = load_gains(name)
            sets = tune_sets(g, a.seeds, a.runs, steps)
            evs = fly(ex, sets, np.zeros((1, 0)), ())            # the file itself: no searched field
            print(f"{name}: {summary(criteria(evs, sets, a.seeds)[0])}", flush=True)
    return 0


def cmd_search(a) -> int:
    start = load_gains(a.start)
    steps = steps_for(a.random, a.steps_seed)
    sets = tune_sets(start, a.seeds, a.runs, steps)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([a.seed, 0x1010])
    lo, hi = np.log([s[2] for s in SPACE]), np.log([s[3] for s in SPACE])
    mu, sigma = theta_of(start, SPACE), np.full(len(SPACE), a.sigma)
    best = (math.inf, None, None)
    t0 = time.perf_counter()
    log = (out / "candidates.jsonl").open("a")
    with make_executor(a.executor) as ex:
        for gen in range(a.generations):
            cand = np.clip(mu + sigma * rng.standard_normal((a.population, len(SPACE))), lo, hi)
            cand[0] = mu
            if best[1] is not None:
                cand[1] = best[1]
            crit = criteria(fly(ex, sets, cand, SPACE), sets, a.seeds)
            s = np.array([d["score"] for d in crit])
            for c, d in zip(cand, crit):
                log.write(json.dumps({"generation": gen, "gains": {f: float(np.exp(c[k])) for k, (_, (f,), _, _)
                                                                   in enumerate(SPACE)}, **d}) + "\n")
            log.flush()
            order = np.argsort(s, kind="stable")
            if s[order[0]] < best[0]:
                best = (float(s[order[0]]), cand[order[0]].copy(), crit[order[0]])
            elite = cand[order[:max(2, a.population // 4)]]
            mu = elite.mean(axis=0)
            sigma = np.maximum(0.6 * sigma + 0.4 * elite.std(axis=0), 0.01)
            print(f"generation {gen + 1}/{a.generations} ({time.perf_counter() - t0:.0f} s): this {s[order[0]]:.4f}, "
                  f"best {summary(best[2])}", flush=True)
    g = gains_of(start, best[1], SPACE)
    (out / "best.toml").write_text(gains_toml(g, f"bench/issue10_search.py search from {a.start}, seeds {a.seeds}, "
                                                 f"{a.runs} runs, steps 14 + --random {a.random} --seed {a.steps_seed}"
                                                 f"\n{summary(best[2])}"))
    print(f"wrote {out / 'best.toml'}")
    return 0


def _rows(paths) -> list:
    rows = []
    for p in paths:
        if Path(p).exists():
            rows += [json.loads(line) for line in Path(p).read_text().splitlines() if line.strip()]
    return rows


TERMS = lambda d: [k for k in d if k not in ("failed", "steps.worst", "steps.each", "score", "generation", "gains",  # noqa: E731
                                             "round")]


def refine_step(rows: list, radius: float, k: int, rng) -> np.ndarray:
    """Sequential linear programming on the minimax: fit every criterion near the best row linearly (weighted least
    squares in log coordinates, weights falling off at 2 x radius), then minimise t subject to model_i(theta) <= t for
    every criterion above 0.6 of its limit, |theta_j - best_j| <= radius; returns k points: the LP step, half of it and
    k - 2 around it (0.3 x radius)."""
    from scipy.optimize import linprog
    names = [s[1][0] for s in SPACE]
    ok = [r for r in rows if not r["failed"] and all(n in r["gains"] for n in names)]
    X = np.log([[r["gains"][n] for n in names] for r in ok])
    best = min(range(len(ok)), key=lambda i: ok[i]["score"])
    x0 = X[best]
    w = np.exp(-((X - x0) ** 2).sum(axis=1) / (2 * (2 * radius) ** 2))
    for r in ok:                              # each step's overshoot its own (smoother) term, the max is not linear
        r.update({f"step.{i}": v for i, v in enumerate(r.get("steps.each", []))})
    terms = [t for t in TERMS(ok[best]) if t != "steps.overshoot" and all(t in r for r in ok) and ok[best][t] >= 0.6]
    A = np.c_[X - x0, np.ones(len(ok))] * np.sqrt(w)[:, None]
    ridge = 1e-3 * np.eye(A.shape[1])
    ridge[-1, -1] = 0.0
    rows_lp, rhs = [], []
    for t in terms:
        y = np.array([r[t] for r in ok]) * np.sqrt(w)
        coef = np.linalg.solve(A.T @ A + ridge, A.T @ y)
        rows_lp.append(np.r_[coef[:-1], -1.0])                 # g . d - t <= -c0
        rhs.append(-coef[-1])
    n = len(names)
    lo, hi = np.log([s[2] for s in SPACE]), np.log([s[3] for s in SPACE])
    bounds = [(max(-radius, lo[j] - x0[j]), min(radius, hi[j] - x0[j])) for j in range(n)] + [(None, None)]
    lp = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.array(rows_lp), b_ub=np.array(rhs), bounds=bounds)
    d = lp.x[:n] if lp.success else np.zeros(n)
    print(f"refine: {len(ok)} rows, {len(terms)} active criteria ({', '.join(terms)}), LP predicts "
          f"{lp.x[-1] if lp.success else float('nan'):.4f} (best row {ok[best]['score']:.4f})", flush=True)
    pts = [x0 + d, x0 + 0.5 * d] + [x0 + d + 0.3 * radius * rng.standard_normal(n) for _ in range(k - 2)]
    return np.clip(np.array(pts), lo, hi)


def cmd_refine(a) -> int:
    start = load_gains(a.start)
    sets = tune_sets(start, a.seeds, a.runs, steps_for(a.random, a.steps_seed))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([a.seed, 0x5EF1])
    log_path = out / "candidates.jsonl"
    t0 = time.perf_counter()
    with make_executor(a.executor) as ex:
        for rnd in range(a.rounds):
            rows = _rows(list(a.history) + [log_path])
            cand = refine_step(rows, a.radius, a.points, rng)
            crit = criteria(fly(ex, sets, cand, SPACE), sets, a.seeds)
            with log_path.open("a") as log:
                for c, d in zip(cand, crit):
                    log.write(json.dumps({"round": rnd, "gains": {f: float(np.exp(c[k])) for k, (_, (f,), _, _)
                                                                  in enumerate(SPACE)}, **d}) + "\n")
            i = int(np.argmin([d["score"] for d in crit]))
            print(f"round {rnd + 1}/{a.rounds} ({time.perf_counter() - t0:.0f} s): {summary(crit[i])}", flush=True)
    rows = [r for r in _rows(list(a.history) + [log_path]) if not r["failed"]]
    b = min(rows, key=lambda r: r["score"])
    g = start.replace(**b["gains"])
    (out / "best.toml").write_text(gains_toml(g, f"bench/issue10_search.py refine, seeds {a.seeds}, {a.runs} runs, "
                                                 f"steps 14 + --random {a.random} --seed {a.steps_seed}\n{summary(b)}"))
    print(f"wrote {out / 'best.toml'}: {summary(b)}")
    return 0


def reference_overshoot(gains, sc: Scenario, run: int) -> tuple:
    """(ref overshoot x, y [% of the step]) of run `run` of the scenario: the raw PlanarShaper state recorded."""
    from quadlink.control import reference as ref
    from quadlink.sim.batch import simulate_batch
    from quadlink.studies.montecarlo import sample
    peak = [-math.inf, -math.inf]
    step = ref.PlanarShaper.step
    tx, ty = sc.target[0], sc.target[1]

    def recorded(self, *args, **kw):
        out = step(self, *args, **kw)
        for k, (r, t) in enumerate(((self.rx, tx), (self.ry, ty))):
            if t != 0.0:
                peak[k] = max(peak[k], float(np.max((np.asarray(r) - t) * math.copysign(1.0, t))) / abs(t) * 100.0)
        return out
    plant, wind, _ = sample(sc, run, run + 1)
    ref.PlanarShaper.step = recorded
    try:
        simulate_batch(plant, gains, sc.target, sc.duration_s, model=sc.airframe, wind=wind, hold_s=sc.hold_s)
    finally:
        ref.PlanarShaper.step = step
    return tuple(max(v, 0.0) if math.isfinite(v) else 0.0 for v in peak)


def cmd_tail(a) -> int:
    from quadlink.studies.montecarlo import run_chunk
    g = load_gains(a.gains[0])
    rows = []
    for s in a.seeds:
        sc = Scenario(airframe=load_airframe(), gains=g, vary=VARY, wind_mean_m_s=3.0, wind_gust_m_s=1.0,
                      target=(10.0, 10.0, 10.0), duration_s=10.0, seed=s)
        r = run_chunk((sc, 0, a.runs))
        os_ = np.stack([r[f"{ax}_overshoot_pct"] for ax in "xyz"], axis=1)
        for i in np.argsort(-np.nanmax(os_, axis=1))[:a.worst]:
            rows.append((float(np.nanmax(os_[i])), s, int(i), os_[i], {k: float(r[k][i]) for k in (
                "mass_kg", "thrust_to_weight", "motor_tau_s", "wind_x_m_s", "wind_y_m_s")}, sc))
    rows.sort(key=lambda t: -t[0])
    print(f"{a.gains[0]}: the {a.worst} largest overshoots over seeds {a.seeds} ({a.runs} runs each)")
    print("overshoot x / y / z [%] | seed#run | mass [kg]  T/W  motor lag [ms]  wind x, y [m/s] | raw ref x / y [%]")
    for mx, s, i, o, p, sc in rows[:a.worst]:
        rx, ry = reference_overshoot(g, sc, i)
        print(f"{o[0]:5.2f} / {o[1]:5.2f} / {o[2]:5.2f} | {s}#{i} | {p['mass_kg']:.3f}  {p['thrust_to_weight']:.2f}  "
              f"{p['motor_tau_s'] * 1e3:4.1f}  ({p['wind_x_m_s']:+.1f}, {p['wind_y_m_s']:+.1f}) | {rx:.2f} / {ry:.2f}",
              flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("score", "search", "refine", "tail"):
        p = sub.add_parser(name)
        p.add_argument("--seeds", default="42,99", type=lambda t: [int(s) for s in t.split(",")])
        p.add_argument("--runs", type=int, default=500)
        p.add_argument("--random", type=int, default=40)
        p.add_argument("--steps-seed", type=int, default=7)
        p.add_argument("--executor", default="local:2")
        p.add_argument("--limits", default="{}", type=json.loads,
                       help='tighter limits for a search with margin, e.g. \'{"mc_overshoot_max": 3.5, "steps_overshoot": '
                            '1.2}\' (keys of LIMITS; the printed figures stay in the issue\'s units)')
        if name in ("score", "tail"):
            p.add_argument("gains", nargs="+" if name == "score" else 1)
            if name == "tail":
                p.add_argument("--worst", type=int, default=10, help="how many runs (default 10)")
        elif name == "refine":
            p.add_argument("--start", default="robust")
            p.add_argument("--history", nargs="*", default=[], help="candidates.jsonl files of earlier runs")
            p.add_argument("--rounds", type=int, default=6)
            p.add_argument("--points", type=int, default=6)
            p.add_argument("--radius", type=float, default=0.08)
            p.add_argument("--seed", type=int, default=0)
            p.add_argument("--out", default="out/issue10")
        else:
            p.add_argument("--start", default="robust")
            p.add_argument("--population", type=int, default=16)
            p.add_argument("--generations", type=int, default=10)
            p.add_argument("--sigma", type=float, default=0.08)
            p.add_argument("--seed", type=int, default=0)
            p.add_argument("--out", default="out/issue10")
    a = ap.parse_args(argv)
    bad = set(a.limits) - set(LIMITS)
    if bad:
        ap.error(f"--limits: unknown keys {sorted(bad)} (choose from {sorted(LIMITS)})")
    LIMITS.update({k: float(v) for k, v in a.limits.items()})
    return {"score": cmd_score, "search": cmd_search, "refine": cmd_refine, "tail": cmd_tail}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
