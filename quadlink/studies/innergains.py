"""Gains tuned with the autopilot's inner loop in the loop, for `quadlink fly --output attitude|rates`
(quadlink/gains/robust_inner.toml; docs/control.md, "Gains through an autopilot's inner loop").

robust.toml was tuned offline against the paper's attitude SMC (a ~0.08 s attitude response). Flown through PX4's
or ArduPilot's own attitude and rate loops (0.15-0.35 s), its x/y loop -- the boundary-layer slope
k_switch_xy / boundary_layer is ~8/s on top of k_linear_xy -- overshoots 8-19 %. Here the same robust law (eso)
is tuned over a *population of inner loops* (quadlink.sim.innerlag.population: the PX4 and ArduPilot defaults
and slower vehicles of each kind) x both outputs x steps, each flown offline through
quadlink.sim.innerlag.ThroughInnerLoop -- with the outer loop adapted to the reported response exactly as in
flight (lagged references, x/y bandwidth limit, the rates output's P gain: offboard/inner.adapt_outer_loop).

Search: the cross-entropy method of quadlink.studies.tuning over the x/y loop, the observer's x/y bandwidth, the
reference limits and the boundary layer (SPACE below); the attitude gains do not fly (the autopilot closes the
attitude loop) and the attitude command filter stays (it sets the reference lag, one value per batch).
Score: max over (inner loop, output, step, moving axis) of settling / the offline settling of the same step
with the paper's gains (what bench/matrix.py judges against, <= 1.6 there); feasible only if every case
converges with overshoot <= max_overshoot_pct on every moving axis.
"""
from __future__ import annotations

import math

import numpy as np

from quadlink.core.frames import flip_vec
from quadlink.core.params import Gains
from quadlink.sim.batch import AXES
from quadlink.sim.innerlag import INNER_OUTPUTS, population, simulate_through
from quadlink.studies.tuning import _box, gains_of, stacked_gains, theta_of

SPACE = (
    ("alpha_xy", ("alpha_xy_1_s",), 0.3, 6.0),
    ("k_switch_xy", ("k_switch_xy_m_s2",), 0.01, 2.0),
    ("k_linear_xy", ("k_linear_xy_1_s",), 0.3, 8.0),
    ("observer_xy", ("observer_xy_rad_s",), 0.5, 15.0),
    ("speed_max_xy", ("speed_max_xy_m_s",), 2.0, 12.0),
    ("accel_max_xy", ("accel_max_xy_m_s2",), 2.0, 10.0),
    ("envelope_fraction", ("envelope_fraction",), 0.5, 1.0),
    ("jerk_filter", ("jerk_filter_s",), 0.02, 0.5),
    ("boundary_layer", ("boundary_layer",), 0.02, 0.5),
    ("reserve_disturbance", ("reserve_disturbance_fraction",), 0.1, 2.0),
    ("speed_max_z", ("speed_max_z_m_s",), 2.0, 15.0),
    ("accel_max_z", ("accel_max_z_m_s2",), 2.0, 12.0),
    ("accel_max_z_down", ("accel_max_z_down_m_s2",), 2.0, 9.5),
)
STEPS_NED = ((3.0, -2.0, -4.0), (10.0, -10.0, -10.0))
MOVING_M = 0.5


def offline_settling(step_ned, gains: Gains, duration_s: float = 20.0) -> dict:
    """{axis: settling [s]} of `quadlink simulate` for this NED step (what bench/matrix.py compares against)."""
    from quadlink.analysis import metrics
    from quadlink.core.params import load_airframe
    from quadlink.sim.closedloop import simulate
    g = gains if gains.function != "sign" else gains.replace(function="sat")
    m = metrics.sim_metrics(simulate(load_airframe(), g, flip_vec(step_ned), duration_s))
    return {a: m[a]["settling_time_s"] for a in AXES}


def cases(inner_models=None, outputs=INNER_OUTPUTS, steps=STEPS_NED) -> list:
    """(InnerLoopModel, output, step NED) for every combination."""
    return [(m, o, s) for m in (inner_models or population()) for o in outputs for s in steps]


def evaluate(base: Gains, thetas: np.ndarray, case_list, reference: dict, duration_s: float = 10.0,
             space=SPACE) -> dict:
    """Fly every candidate through every case (one batch per case); (P, cases, 3) settling ratios and
    overshoots, NaN on axes that do not move."""
    thetas = np.atleast_2d(thetas)
    p = thetas.shape[0]
    g = stacked_gains(base, thetas, 1, space)
    ratio = np.full((p, len(case_list), 3), np.nan)
    over = np.full((p, len(case_list), 3), np.nan)
    for j, (m, o, s) in enumerate(case_list):
        r = simulate_through(m, o, g, flip_vec(s), duration_s)
        ref = reference[tuple(s)]
        for k, a in enumerate(AXES):
            if abs(s["xyz".index(a)]) < MOVING_M:
                continue
            ts = np.where(np.isfinite(r.settling_s[a]) & ~r.diverged, r.settling_s[a], np.inf)
            ratio[:, j, k] = ts / ref[a]
            over[:, j, k] = np.nan_to_num(r.overshoot_pct[a], nan=100.0)
    return {"ratio": ratio, "overshoot": over}


def score(ev: dict, max_overshoot_pct: float) -> tuple:
    """(score (P,), feasible (P,), worst ratio (P,)): worst ratio if every case converges within the overshoot
    limit, else 1000 + the overshoot excess + 10 per unconverged case."""
    r, o = ev["ratio"], ev["overshoot"]
    worst = np.nanmax(np.where(np.isfinite(r) | np.isnan(r), r, np.inf), axis=(1, 2))
    n_fail = np.isinf(r).sum(axis=(1, 2))
    excess = np.nansum(np.maximum(o - max_overshoot_pct, 0.0), axis=(1, 2))
    feasible = (n_fail == 0) & (excess == 0)
    return np.where(feasible, worst, 1000.0 + 10.0 * n_fail + excess), feasible, worst


def cem(base: Gains, case_list, reference: dict, *, population_size: int = 16, generations: int = 8,
        max_overshoot_pct: float = 3.0, seed: int = 0, sigma0: float = 0.4, duration_s: float = 10.0,
        on_generation=None, space=SPACE) -> dict:
    """Cross-entropy search from `base` over `space` (as quadlink.studies.tuning.cem); the best candidate."""
    rng = np.random.default_rng([seed, 0x1AA6])
    lo, hi = _box(space)
    mu, sigma = theta_of(base, space), np.full(len(space), sigma0)
    best = {"score": math.inf}
    for gen in range(generations):
        cand = np.clip(mu + sigma * rng.standard_normal((population_size, len(space))), lo, hi)
        cand[0] = mu
        if math.isfinite(best["score"]):
            cand[1] = best["theta"]
        ev = evaluate(base, cand, case_list, reference, duration_s, space)
        s, feas, worst = score(ev, max_overshoot_pct)
        order = np.argsort(s, kind="stable")
        i0 = int(order[0])
        if s[i0] < best["score"]:
            best = {"score": float(s[i0]), "theta": cand[i0].copy(), "feasible": bool(feas[i0]),
                    "worst_ratio": float(worst[i0]), "generation": gen,
                    "ratio": ev["ratio"][i0], "overshoot": ev["overshoot"][i0]}
        elite = cand[order[:max(2, population_size // 4)]]
        mu = elite.mean(axis=0)
        sigma = np.maximum(0.6 * sigma + 0.4 * elite.std(axis=0), 0.03)
        if on_generation:
            on_generation({"generation": gen, "best_score": best["score"], "gen_best": float(s[i0]),
                           "feasible": int(feas.sum())})
    best["gains"] = gains_of(base, best["theta"], space)
    return best


__all__ = ["SPACE", "STEPS_NED", "cases", "cem", "evaluate", "offline_settling", "score"]
