"""Gain tuning toward the time-optimal bound, on the batch engine (`quadlink tune`).

Search space: the SMC gains of roll/pitch (tied: the airframe is symmetric), altitude and the position
loop, the reference shaper's speed/acceleration limits (z up and down separately), the share of the
tilt/thrust envelope the reference may use, its jerk filter (per-vehicle windows: quadlink.control.
reference.MovingAverage), the attitude command filter and the boundary layer -- in log coordinates
between the bounds of SPACE. Yaw gains, the tilt limit and the switching
function stay as given (the tilt limit defines the bang-bang bound itself).

Objective ("settling"): for every vehicle m of the Monte Carlo set and axis a, r_ma = settling / the
bang-bang settling bound of *that* vehicle (quadlink.analysis.bangbang, its own mass and thrust); the score is
max_(m,a) r_ma. ("nominal-settling": max_a r_0a, vehicle 0 only; the rest of the set only constrains.) A candidate is feasible if every vehicle converges (2 % band, held to the end) and every
overshoot is <= max_overshoot_pct; infeasible candidates rank after all feasible ones, by violation.
Vehicle 0 of the set is the nominal airframe in calm air (T/W ~ 2, the issue's reference case); the
others are Monte Carlo draws (mass, inertia, wind, ...) with the controller believing the nominal model.
TuneSet.targets adds more steps: the nominal vehicle, calm, flown once to each of them (after the set). They
must converge and keep overshoot <= max_overshoot_targets_pct on every axis that moves; in the objectives they
count as nominal vehicles (settling against their own bound), and "population" adds the term
mean over the targets of (worst moving axis settling / its bound) / TARGETS_GOAL. "criteria" is issue 10's whole
criterion set in the worst-case form (`criteria` below: every term a ratio to its limit, the score their max).

Search: the cross-entropy method -- sample a population around the mean, keep the best quarter, move the
mean and shrink the spread toward them -- with each generation's population x set flown as ONE batch
(per-vehicle gains), split over the executor by candidates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadlink.analysis import bangbang
from quadlink.sim.batch import AXES, Stacked, replace_columns, simulate_batch
from quadlink.studies.montecarlo import Scenario, sample
from quadlink.core.params import Gains, to_mapping

# (name, Gains fields set together, low, high)
SPACE = (
    ("alpha_att", ("alpha_roll_1_s", "alpha_pitch_1_s"), 1.0, 40.0),
    ("k_switch_att", ("k_switch_roll_rad_s2", "k_switch_pitch_rad_s2"), 0.1, 100.0),
    ("k_linear_att", ("k_linear_roll_1_s", "k_linear_pitch_1_s"), 0.5, 80.0),
    ("alpha_z", ("alpha_z_1_s",), 0.5, 20.0),
    ("k_switch_z", ("k_switch_z_m_s2",), 0.1, 20.0),
    ("k_linear_z", ("k_linear_z_1_s",), 0.5, 40.0),
    ("alpha_xy", ("alpha_xy_1_s",), 0.3, 10.0),
    ("k_switch_xy", ("k_switch_xy_m_s2",), 0.05, 10.0),
    ("k_linear_xy", ("k_linear_xy_1_s",), 0.3, 20.0),
    ("speed_max_xy", ("speed_max_xy_m_s",), 2.0, 15.0),
    ("accel_max_xy", ("accel_max_xy_m_s2",), 2.0, 12.0),
    ("speed_max_z", ("speed_max_z_m_s",), 2.0, 15.0),
    ("accel_max_z", ("accel_max_z_m_s2",), 2.0, 12.0),
    ("attitude_filter_wn", ("attitude_filter_wn_rad_s",), 8.0, 80.0),
    ("boundary_layer", ("boundary_layer",), 0.005, 1.0),
    # the reference envelope (formerly constants of quadlink.control): the share of the tilt/thrust envelope
    # the reference may use, the vertical reference's down limit (the bound brakes a climb at g), the
    # jerk-limiting moving average
    ("envelope_fraction", ("envelope_fraction",), 0.5, 1.0),
    ("accel_max_z_down", ("accel_max_z_down_m_s2",), 2.0, 9.5),
    ("jerk_filter", ("jerk_filter_s",), 0.02, 0.5),
)
# the robust laws' own parameters (quadlink/control/laws.py, observer.py), searched when the law uses them
RESERVE_SPACE = (
    ("thrust_ceiling", ("thrust_ceiling_fraction",), 0.6, 1.0),
    ("ceiling_attitude_gain", ("ceiling_attitude_gain_s_rad",), 0.01, 2.0),
    ("ceiling_recovery", ("ceiling_recovery_1_s",), 0.02, 20.0),
)
OBSERVER_SPACE = (
    ("observer_z", ("observer_z_rad_s",), 2.0, 40.0),
    ("observer_xy", ("observer_xy_rad_s",), 1.0, 30.0),
    ("observer_att", ("observer_att_rad_s",), 5.0, 100.0),
    ("reserve_z", ("reserve_z_m_s2",), 0.01, 5.0),
    ("reserve_z_fraction", ("reserve_z_fraction",), 0.01, 0.5),
    ("reserve_disturbance", ("reserve_disturbance_fraction",), 0.1, 2.0),
    ("z_lag_priority", ("z_lag_priority_1_s",), 0.05, 20.0),
    ("xy_brake_after_z", ("xy_brake_after_z_fraction",), 0.02, 1.0),
)
# the reference budget (docs/history/batch-sessions.md "Session 6: the reference budget"; control.md 11.3): the tilt
# and thrust the x/y reference leaves to the feedback, the x/y feedback's look-back on the reference, the tilt's
# look-ahead on the falling vertical thrust, the gentler braking of descents. A field at 0 (off) in the start gains
# enters at its box's low edge, i.e. nearly off
BUDGET_SPACE = (
    ("reserve_tilt", ("reserve_tilt_deg",), 0.1, 15.0),
    ("reserve_thrust", ("reserve_thrust_m_s2",), 0.01, 3.0),
    ("xy_feedback_delay", ("xy_feedback_delay_s",), 0.005, 0.3),
    ("tilt_z_lead", ("tilt_z_lead_s",), 0.005, 0.3),
    ("accel_max_z_brake_descent", ("accel_max_z_brake_descent_m_s2",), 1.0, 9.5),
)
INTEGRAL_SPACE = (
    ("k_integral_z", ("k_integral_z_1_s",), 0.2, 20.0),
    ("k_integral_xy", ("k_integral_xy_1_s",), 0.2, 20.0),
)
TWIST_SPACE = (
    ("k_twist_z", ("k_twist_z_m_s3",), 0.1, 100.0),
    ("k_twist_xy", ("k_twist_xy_m_s3",), 0.1, 100.0),
)


def space_for(law: str = "paper") -> tuple:
    """The search space for a law: SPACE, the thrust ceiling and the reference budget, plus the law's own
    parameters (the paper law: SPACE alone)."""
    from quadlink.control.laws import LAWS, check_law
    kind, observer = LAWS[check_law(law)]
    extra = RESERVE_SPACE + BUDGET_SPACE + (OBSERVER_SPACE if observer else ()) + \
        {"paper": (), "integral": INTEGRAL_SPACE, "st": TWIST_SPACE}[kind]
    return SPACE + (extra if law != "paper" else ())


def _box(space):
    return np.log([s[2] for s in space]), np.log([s[3] for s in space])


LO, HI = _box(SPACE)


def _value(g: Gains, name: str) -> float:
    """The value a field acts with: accel_max_z_down_m_s2 = 0 means 'same as accel_max_z_m_s2'."""
    v = getattr(g, name)
    return g.accel_max_z_m_s2 if name == "accel_max_z_down_m_s2" and v == 0 else v


def theta_of(g: Gains, space=SPACE) -> np.ndarray:
    """Gains -> log-parameter vector (clipped into the search box)."""
    lo, hi = _box(space)
    # a field at 0 (e.g. reserve_z_fraction, off) starts at the box's low edge
    return np.clip(np.log(np.maximum([_value(g, s[1][0]) for s in space], 1e-300)), lo, hi)


def gains_of(base: Gains, theta, space=SPACE) -> Gains:
    lo, hi = _box(space)
    v = np.exp(np.clip(theta, lo, hi))
    kw = {f: float(v[k]) for k, s in enumerate(space) for f in s[1]}
    return base.replace(**kw)


def stacked_gains(base: Gains, thetas: np.ndarray, m: int, space=SPACE) -> Stacked:
    """Per-vehicle gains for candidates x m vehicles (candidate-major)."""
    lo, hi = _box(space)
    v = np.exp(np.clip(thetas, lo, hi))                 # (P, D)
    cols = {f: np.repeat(v[:, k], m) for k, s in enumerate(space) for f in s[1]}
    return replace_columns(Stacked.broadcast(base, thetas.shape[0] * m), **cols)


@dataclass(frozen=True)
class TuneSet:
    """The Monte Carlo set every candidate flies: vehicle 0 nominal and calm, then runs 0..m-2 of `scenario`
    (all to scenario.target), then the nominal vehicle, calm, once to each of `targets` ((x, y, z) [m])."""
    scenario: Scenario
    m: int
    targets: tuple = ()

    def __post_init__(self):
        for t in self.targets:
            if len(t) != 3 or not all(math.isfinite(float(c)) for c in t) or not any(float(c) for c in t):
                raise ValueError(f"TuneSet target must be 3 finite numbers, not all 0, got {t!r}")

    @property
    def n(self) -> int:
        """Vehicles a candidate flies: the set plus one per extra target."""
        return self.m + len(self.targets)

    def plants(self):
        sc = self.scenario
        plant, wind, _ = sample(sc, 0, self.m - 1) if self.m > 1 else (None, None, None)
        # vehicle 0 (and the extra targets' vehicles): the nominal airframe exactly as given (calm air, its own
        # drag), the case the bang-bang bound and `quadlink simulate` describe
        rows = [sc.airframe] + ([plant.row(i) for i in range(self.m - 1)] if plant is not None else []) \
            + [sc.airframe] * len(self.targets)
        return rows, wind

    def target_rows(self) -> np.ndarray:
        """(n, 3) step target of each vehicle."""
        return np.array([self.scenario.target] * self.m + [tuple(t) for t in self.targets], dtype=float)

    def moving(self) -> np.ndarray:
        """(n, 3) True where the vehicle's axis has a step (the others have no settling or overshoot)."""
        return self.target_rows() != 0.0

    def bounds(self) -> np.ndarray:
        """(n, 3) bang-bang settling bounds of each vehicle (its own mass, thrust and target)."""
        rows, _ = self.plants()
        tilt = self.scenario.gains.tilt_max_deg
        return np.array([[bangbang.bounds(r, tilt, t)[a]["settling_time_s"] for a in AXES]
                         for r, t in zip(rows, self.target_rows())])


def _wind_for(wind, p: int, m: int, extra: int = 0):
    """Wind of the set (vehicle 0 and the `extra` target vehicles after the set calm) tiled for p candidates."""
    from quadlink.sim.batch import Wind
    if wind is None:
        return None
    mean = np.concatenate([np.zeros((3, 1)), wind.mean, np.zeros((3, extra))], axis=1)
    k = wind.amp.shape[1]
    pad, tail = np.zeros((3, k, 1)), np.zeros((3, k, extra))
    amp, freq, phase = (np.concatenate([pad, a, tail], axis=2) for a in (wind.amp, wind.freq_hz, wind.phase))
    return Wind(np.tile(mean, p), np.tile(amp, p), np.tile(freq, p), np.tile(phase, p))


def evaluate_chunk(item) -> dict:
    """Worker: fly candidates thetas (P, D) over the tuning set as one batch; per-candidate results."""
    tset, thetas, duration_s = item[:3]
    space = item[3] if len(item) > 3 else SPACE
    sc = tset.scenario
    thetas = np.atleast_2d(thetas)
    p, m, extra = thetas.shape[0], tset.n, len(tset.targets)
    rows, wind = tset.plants()
    plant = Stacked.of([r for _ in range(p) for r in rows])
    gains = stacked_gains(sc.gains, thetas, m, space)
    tg = np.tile(tset.target_rows(), (p, 1))
    target = (tg[:, 0], tg[:, 1], tg[:, 2]) if extra else sc.target
    res = simulate_batch(plant, gains, target, duration_s, model=sc.airframe, rate_hz=sc.rate_hz,
                         physics_hz=sc.physics_hz, wind=_wind_for(wind, p, tset.m, extra), hold_s=sc.hold_s)
    shape = (p, m, 3)
    return {"settling": np.stack([res.settling_s[a] for a in AXES], axis=1).reshape(shape),
            "overshoot": np.stack([res.overshoot_pct[a] for a in AXES], axis=1).reshape(shape),
            "rise": np.stack([res.rise_s[a] for a in AXES], axis=1).reshape(shape),
            "converged": res.converged.reshape(p, m),
            "flips": res.sign_flips_per_s.reshape(p, m, 6), "dudt": res.dudt_rms.reshape(p, m, 4),
            "vehicle_steps": res.vehicle_steps}


OBJECTIVES = ("settling", "nominal-settling", "population", "criteria")
# objective "population": the goals -- nominal settling <= 1.3x its bound, the set's settling <= 1.6x the
# *nominal* vehicle's bound -- as one score max(nominal ratio / 1.3, set p90 of settling / nominal bound / 1.6)
NOMINAL_GOAL, POPULATION_GOAL, POPULATION_QUANTILE = 1.3, 1.6, 0.9
NOMINAL_PENALTY = 4.0
# the extra targets' term of "population": their mean settling / own bound over 2.0 (the paper's gains reach
# 1.2-2.8x on other steps: a small step's bound is short, the linear tail is not)
TARGETS_GOAL = 2.0
# objective "criteria": issue 10's whole criterion set in the worst-case form -- the largest of (nominal settling / its
# bound / 1.3, nominal overshoot / max_overshoot_pct, per axis the set's quantile (default 0.95, linear like
# `quadlink montecarlo`'s p95) of settling / nominal bound / 1.6, the set's overshoot p95 / 2 % and max / 5 %
# (max_overshoot_set_pct), the targets' worst overshoot / 2 % (max_overshoot_targets_pct)); feasible = every vehicle
# converges. 1.0 is on a limit; 1 - score is the margin of the worst criterion.
CRITERIA_QUANTILE, CRITERIA_OVERSHOOT_P95, CRITERIA_OVERSHOOT_MAX, CRITERIA_OVERSHOOT_TARGETS = 0.95, 2.0, 5.0, 2.0


def criteria(ev: dict, bounds: np.ndarray, n_set: int, moving: np.ndarray, max_overshoot_pct: float = 1.0,
             max_overshoot_set_pct: float | None = None, max_overshoot_targets_pct: float | None = None,
             quantile: float = CRITERIA_QUANTILE) -> dict:
    """Objective "criteria" term by term: name -> (P, 3) ratios to the issue's limits (1.0 = on the limit; the
    targets' term is (P, 1)). Vehicle 0 is the nominal one, 1..n_set-1 the set, n_set.. the targets (nominal)."""
    os_set = CRITERIA_OVERSHOOT_MAX if max_overshoot_set_pct is None else max_overshoot_set_pct
    os_tg = CRITERIA_OVERSHOOT_TARGETS if max_overshoot_targets_pct is None else max_overshoot_targets_pct
    st, ov = ev["settling"], ev["overshoot"]
    p = st.shape[0]
    pop = st[:, 1:n_set, :] / bounds[None, :1, :]
    ovs = ov[:, 1:n_set, :]
    out = {"nominal_settling": st[:, 0, :] / bounds[None, 0, :] / NOMINAL_GOAL,
           "nominal_overshoot": ov[:, 0, :] / max_overshoot_pct if max_overshoot_pct > 0 else
           np.where(ov[:, 0, :] > 0, np.inf, 0.0)}
    if pop.shape[1]:
        with np.errstate(invalid="ignore"):
            q = np.array([[np.percentile(c[np.isfinite(c)], 100 * quantile) if np.isfinite(c).any() else np.inf
                           for c in pop[k].T] for k in range(p)])
        out["set_settling"] = q / POPULATION_GOAL
        out["set_overshoot_p95"] = np.nanpercentile(ovs, 95, axis=1) / CRITERIA_OVERSHOOT_P95
        out["set_overshoot_max"] = np.nanmax(ovs, axis=1) / os_set if os_set > 0 else np.inf
    if st.shape[1] > n_set:
        tg = np.where(moving[None, n_set:], np.nan_to_num(ov[:, n_set:], nan=np.inf), -np.inf)
        out["targets_overshoot"] = tg.max(axis=(1, 2))[:, None] / os_tg if os_tg > 0 else np.inf
    return out


def score(ev: dict, bounds: np.ndarray, max_overshoot_pct: float, objective: str = "settling",
          max_overshoot_set_pct: float | None = None, quantile: float = POPULATION_QUANTILE, *,
          n_set: int | None = None, moving: np.ndarray | None = None,
          max_overshoot_targets_pct: float | None = None) -> tuple:
    """(score (P,), feasible (P,), objective value (P,), nominal ratios (P, 3)) -- see the module docstring.

    objective "settling": worst settling/bound over every vehicle and axis of the set;
    "nominal-settling": worst axis of vehicle 0 (nominal, calm) only -- the set then only constrains.
    max_overshoot_set_pct (default: max_overshoot_pct) bounds the overshoot of vehicles 1.. (perturbed, in
    wind); vehicle 0 always has max_overshoot_pct. quantile: the set's quantile objective "population" takes.
    n_set: vehicles 0..n_set-1 are the set, n_set.. the nominal vehicle on TuneSet.targets (default: all are the
    set); their overshoot bound is max_overshoot_targets_pct (default max_overshoot_pct). moving (n, 3): the axes
    that have a step (default all); the others' settling and overshoot (NaN) are ignored."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    n_all = ev["settling"].shape[1]
    n_set = n_all if n_set is None else n_set
    mv = np.ones((n_all, 3), bool) if moving is None else np.asarray(moving, bool)
    if objective == "criteria":
        terms = criteria(ev, bounds, n_set, mv, max_overshoot_pct, max_overshoot_set_pct, max_overshoot_targets_pct,
                         quantile)
        worst = np.max([np.nan_to_num(t, nan=np.inf).max(axis=1) for t in terms.values()], axis=0)
        n_fail = (~ev["converged"]).sum(axis=1)
        feasible = n_fail == 0
        return np.where(feasible, worst, 1000.0 + 10.0 * n_fail), feasible, worst, \
            ev["settling"][:, 0, :] / bounds[None, 0, :]
    settling = np.where(mv[None], ev["settling"], 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(mv[None], settling / np.where(mv, bounds, 1.0)[None], 0.0)
    if objective == "population":
        # the set's p90 per axis, not its worst vehicle: the heaviest, weakest draws (T/W ~ 1.3) cannot reach
        # 1.6x the nominal bound at all, and a max would tune the gains for them alone
        pop = settling[:, 1:n_set, :] / bounds[None, :1, :]
        pop = np.where(np.isfinite(pop), pop, np.inf)
        q = np.quantile(pop, quantile, axis=1, method="higher")[:, None, :] if pop.shape[1] else \
            np.zeros_like(ratio[:, :1, :])
        parts = [ratio[:, :1, :] / NOMINAL_GOAL, q / POPULATION_GOAL]
        if n_all > n_set:
            ext = np.where(np.isfinite(ratio[:, n_set:, :]), ratio[:, n_set:, :], np.inf).max(axis=2).mean(axis=1)
            parts.append(np.broadcast_to((ext / TARGETS_GOAL)[:, None, None], (ratio.shape[0], 1, 3)))
        r = np.concatenate(parts, axis=1)
    else:
        r = ratio if objective == "settling" else np.concatenate([ratio[:, :1, :], ratio[:, n_set:, :]], axis=1)
    worst = np.where(np.isfinite(r), r, np.inf).max(axis=(1, 2))
    if objective == "population":
        # the nominal goal is a hard one: above 1.3x the score grows NOMINAL_PENALTY times faster, so a set quantile
        # that cannot reach 1.6x does not buy its last percent with the nominal step
        over = np.nan_to_num(ratio[:, 0, :].max(axis=1) / NOMINAL_GOAL - 1.0, nan=np.inf)
        worst = worst + NOMINAL_PENALTY * np.maximum(over, 0.0)
    n_fail = (~ev["converged"]).sum(axis=1)
    m = ev["overshoot"].shape[1]
    lim = np.full((1, m, 1), max_overshoot_pct if max_overshoot_set_pct is None else max_overshoot_set_pct)
    lim[0, 0, 0] = max_overshoot_pct
    lim[0, n_set:, 0] = max_overshoot_pct if max_overshoot_targets_pct is None else max_overshoot_targets_pct
    excess = np.nan_to_num(np.maximum(ev["overshoot"] - lim, 0.0), nan=100.0)
    excess = np.where(mv[None], excess, 0.0).sum(axis=(1, 2))
    feasible = (n_fail == 0) & (excess == 0)
    s = np.where(feasible, worst, 1000.0 + 10.0 * n_fail + excess)
    return s, feasible, worst, ratio[:, 0, :]


def evaluate(executor, tset: TuneSet, thetas: np.ndarray, duration_s: float, space=SPACE) -> dict:
    """All candidates through the executor, one item per worker; merged in candidate order."""
    p = thetas.shape[0]
    k = max(1, min(executor.workers, p))
    parts = np.array_split(np.arange(p), k)
    items = [(tset, thetas[idx], duration_s, space) for idx in parts]
    out: list = [None] * k
    for i, r in executor.imap_unordered(evaluate_chunk, items):
        out[i] = r
    merged = {key: np.concatenate([o[key] for o in out]) for key in out[0] if key != "vehicle_steps"}
    merged["vehicle_steps"] = sum(o["vehicle_steps"] for o in out)
    return merged


def cem(executor, tset: TuneSet, start: Gains, *, population: int = 32, generations: int = 15,
        max_overshoot_pct: float = 1.0, duration_s: float = 8.0, seed: int = 0, sigma0: float = 0.6,
        elite_frac: float = 0.25, on_generation=None, objective: str = "settling",
        max_overshoot_set_pct: float | None = None, space=SPACE, quantile: float = POPULATION_QUANTILE,
        max_overshoot_targets_pct: float | None = None) -> dict:
    """Cross-entropy search from `start`; returns the best candidate with its per-vehicle results."""
    rng = np.random.default_rng([seed, 0x7E5E])
    bounds = tset.bounds()
    lo, hi = _box(space)
    mu, sigma = theta_of(start, space), np.full(len(space), sigma0)
    best = {"score": math.inf}
    history = []
    steps = 0
    for gen in range(generations):
        cand = mu + sigma * rng.standard_normal((population, len(space)))
        cand[0] = mu
        if math.isfinite(best["score"]):
            cand[1] = best["theta"]
        cand = np.clip(cand, lo, hi)
        ev = evaluate(executor, tset, cand, duration_s, space)
        steps += ev["vehicle_steps"]
        s, feas, worst, nom = score(ev, bounds, max_overshoot_pct, objective, max_overshoot_set_pct, quantile,
                                    n_set=tset.m, moving=tset.moving(),
                                    max_overshoot_targets_pct=max_overshoot_targets_pct)
        order = np.argsort(s, kind="stable")
        i0 = int(order[0])
        if s[i0] < best["score"]:
            best = {"score": float(s[i0]), "theta": cand[i0].copy(), "feasible": bool(feas[i0]),
                    "worst_ratio": float(worst[i0]), "nominal_ratio": nom[i0].tolist(), "generation": gen,
                    **{k: ev[k][i0] for k in ("settling", "overshoot", "rise", "converged", "flips", "dudt")}}
        elite = cand[order[:max(2, int(round(elite_frac * population)))]]
        mu = elite.mean(axis=0)
        sigma = np.maximum(0.6 * sigma + 0.4 * elite.std(axis=0), 0.03)
        rec = {"generation": gen, "best_score": best["score"], "gen_best": float(s[i0]),
               "feasible": int(feas.sum()), "population": population}
        history.append(rec)
        if on_generation:
            on_generation(rec)
    best["history"] = history
    best["bounds"] = bounds
    best["vehicle_steps"] = steps
    return best


def gains_toml(g: Gains, header: str) -> str:
    """A gains file quadlink.core.params.load_gains reads back to `g` (floats written with repr: exact)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    for section, table in to_mapping(g).items():
        lines.append("")
        lines.append(f"[{section}]")
        for k, v in table.items():
            lines.append(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {float(v)!r}")
    return "\n".join(lines) + "\n"


__all__ = ["SPACE", "BUDGET_SPACE", "space_for", "TuneSet", "cem", "criteria", "evaluate", "evaluate_chunk", "gains_of", "gains_toml", "score",
           "stacked_gains", "theta_of"]
