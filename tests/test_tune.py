"""quadlink tune: the search machinery and the gains file it writes."""
import json

import numpy as np
import pytest

from quadlink import cli
from quadlink.analysis import bangbang
from quadlink.analysis import metrics
from quadlink.studies.montecarlo import Scenario
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.closedloop import simulate
from quadlink.studies.tuning import (SPACE, TuneSet, _value, criteria, evaluate_chunk, gains_of, gains_toml, score,
                                     theta_of)

AF, G = load_airframe(), load_gains()


def test_gains_toml_round_trips_exactly(tmp_path):
    g = gains_of(G.replace(function="sat"), theta_of(G) + 0.123456789)
    p = tmp_path / "g.toml"
    p.write_text(gains_toml(g, "header line\nsecond"))
    assert load_gains(p) == g


def test_theta_round_trip_and_box():
    back = gains_of(G, theta_of(G))
    for name, flds, lo, hi in SPACE:
        for f in flds:
            want = min(max(_value(G, f), lo), hi)             # inside the box: unchanged; outside: its edge
            assert getattr(back, f) == pytest.approx(want, rel=1e-12), f
    big = gains_of(G, theta_of(G) + 100.0)
    for name, flds, lo, hi in SPACE:
        assert all(getattr(big, f) == pytest.approx(hi) for f in flds)


def test_score_ranks_infeasible_after_feasible_and_uses_each_vehicles_bound():
    bounds = np.array([[2.0, 2.0, 1.0], [2.0, 2.0, 2.0]])
    ev = {"settling": np.array([[[3.0, 3.0, 1.5], [3.0, 3.0, 3.8]],       # worst ratio 1.9 (vehicle 1, z)
                                [[2.2, 2.2, 1.1], [2.2, 2.2, 2.2]],       # better, but overshoot 2 %
                                [[2.2, 2.2, 1.1], [np.nan, 2.2, 2.2]]]),  # a vehicle never settles
          "overshoot": np.array([[[0.5] * 3] * 2, [[0.5, 2.0, 0.5], [0.5] * 3], [[0.5] * 3] * 2]),
          "converged": np.array([[True, True], [True, True], [True, False]])}
    s, feas, worst, nom = score(ev, bounds, 1.0)
    assert feas.tolist() == [True, False, False]
    assert s[0] == pytest.approx(1.9) and s[1] > 1000 and s[2] > 1000
    np.testing.assert_allclose(nom[0], [1.5, 1.5, 1.5])
    # nominal-settling: only vehicle 0 counts for the objective, the others still constrain
    s2, feas2, worst2, _ = score(ev, bounds, 1.0, "nominal-settling")
    assert feas2.tolist() == feas.tolist() and worst2[0] == pytest.approx(1.5)
    with pytest.raises(ValueError, match="objective"):
        score(ev, bounds, 1.0, "speed")
    # a looser bound for the perturbed vehicles: candidate 1's 2 % is on vehicle 0, so it stays infeasible;
    # with the 2 % moved to vehicle 1 it becomes feasible
    assert score(ev, bounds, 1.0, "settling", 3.0)[1].tolist() == [True, False, False]
    ev2 = dict(ev, overshoot=ev["overshoot"][:, ::-1, :].copy())
    assert score(ev2, bounds, 1.0, "settling", 3.0)[1].tolist() == [True, True, False]


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_candidates_in_one_batch_fly_as_if_alone():
    """Per-vehicle gains are really per vehicle: two candidates in one batch == each candidate alone."""
    sc = Scenario(AF, G.replace(function="sat"), vary=(("mass", 0.2),), duration_s=2.5, seed=1, hold_s=0.0)
    ts = TuneSet(sc, 2)
    th = np.stack([theta_of(G), theta_of(G) + np.linspace(-0.3, 0.3, len(SPACE))])
    both = evaluate_chunk((ts, th, 2.5))
    for k in range(2):
        alone = evaluate_chunk((ts, th[k:k + 1], 2.5))
        for key in ("settling", "overshoot", "rise"):
            np.testing.assert_array_equal(both[key][k], alone[key][0], err_msg=key)
    assert not np.allclose(both["rise"][0], both["rise"][1])


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_cli_writes_gains_that_simulate_reproduces(tmp_path, capsys):
    out = tmp_path / "t"
    code = cli.main(["tune", "--runs", "2", "--population", "4", "--generations", "1", "--duration", "3",
                     "--validate-runs", "0", "--executor", "serial", "--out", str(out), "--quiet"])
    assert code == 0
    tuned = load_gains(out / "gains.toml")
    rep = json.loads((out / "tune.json").read_text())
    # the reported nominal ratios are what simulate + bangbang give for the written file
    m = metrics.sim_metrics(simulate(AF, tuned, (10.0, 10.0, 10.0), 20.0))
    b = bangbang.bounds(AF, tuned.tilt_max_deg, (10.0, 10.0, 10.0))
    for a in "xyz":
        st = m[a]["settling_time_s"]
        want = None if st is None else st / b[a]["settling_time_s"]
        got = rep["nominal"]["ratio"][a]["tuned"]
        assert (got is None and want is None) or got == pytest.approx(want, rel=1e-9)
    text = capsys.readouterr().out
    assert "bang-bang" in text and "chattering" in text and "tuned" in text


def test_tune_rejects_bad_arguments(capsys):
    for argv, needle in ((["--objective", "speed"], "speed"), (["--max-overshoot", "-1"], "-1"),
                         (["--switch", "relay"], "relay"), (["--runs", "x"], "'x'"), (["--sigma", "0"], "--sigma"),
                         (["--controller", "pid"], "PIDGains"), (["--targets", "1,2;3,3,3"], "'1,2'"),
                         (["--targets", "0,0,0"], "--targets")):
        assert cli.main(["tune"] + argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err


def test_shipped_tuned_gains_reach_the_goal_on_the_nominal_step():
    """quadlink/gains/tuned.toml (docs/batch.md): nominal settling <= 1.3x the bang-bang bound on every
    axis, overshoot <= 1 % (the population figures are in the docs, not asserted here)."""
    from importlib import resources
    tuned = load_gains(resources.files("quadlink").joinpath("gains", "tuned.toml"))
    m = metrics.sim_metrics(simulate(AF, tuned, (10.0, 10.0, 10.0), 10.0))
    b = bangbang.bounds(AF, tuned.tilt_max_deg, (10.0, 10.0, 10.0))
    for a in "xyz":
        assert m[a]["settling_time_s"] / b[a]["settling_time_s"] <= 1.3, (a, m[a])
        assert m[a]["overshoot_pct"] <= 1.0, (a, m[a])


def test_population_objective_is_nominal_over_1_3_or_the_sets_p90_over_1_6_of_the_nominal_bound():
    """objective population = max(nominal settling / its bound / 1.3, p90 over the perturbed vehicles of
    settling / the *nominal* bound / 1.6); the worst vehicle alone does not set it (it cannot reach 1.6x)."""
    from quadlink.studies.tuning import NOMINAL_GOAL, POPULATION_GOAL
    m = 21
    bounds = np.tile([[2.0, 2.0, 1.0]], (m, 1)) * np.linspace(1.0, 1.5, m)[:, None]   # own bounds differ
    settle = np.tile([[2.4, 2.4, 1.2]], (m, 1))                                          # nominal 1.2x
    settle[1:, 0] = np.linspace(2.0, 3.0, m - 1)          # perturbed x (20 vehicles; p90 is the 18th)
    settle[-1, 0] = 30.0                                  # one hopeless vehicle
    ev = {"settling": settle[None], "overshoot": np.zeros((1, m, 3)), "converged": np.ones((1, m), bool)}
    s, feas, worst, nom = score(ev, bounds, 1.0, "population")
    p90 = np.quantile(settle[1:, 0] / 2.0, 0.9, method="higher")
    assert feas[0] and s[0] == pytest.approx(max(1.2 / NOMINAL_GOAL, p90 / POPULATION_GOAL))
    assert s[0] < 30.0 / 2.0 / POPULATION_GOAL
    # the nominal goal is hard: 1.32x nominal with a better set scores worse than 1.29x with a set at 1.55x
    two = np.stack([settle, settle])
    two[0, 0, 0], two[0, 1:, 0] = 1.32 * 2.0, 1.5 * 2.0
    two[1, 0, 0], two[1, 1:, 0] = 1.29 * 2.0, 1.55 * 2.0
    ev2 = {"settling": two, "overshoot": np.zeros((2, m, 3)), "converged": np.ones((2, m), bool)}
    s2 = score(ev2, bounds, 1.0, "population")[0]
    assert s2[1] == pytest.approx(1.29 / NOMINAL_GOAL) and s2[0] > s2[1] + 0.05


def test_criteria_objective_is_the_worst_ratio_to_issue_10s_limits():
    """objective criteria: the largest of nominal settling / bound / 1.3, nominal overshoot / 1 %, the set's p95
    (linear, as `quadlink montecarlo` reports it) of settling / the nominal bound / 1.6, the set's overshoot p95 / 2 %
    and max / 5 %, the targets' worst overshoot / 2 % -- whichever is worst sets the score; a run that does not
    converge makes the candidate infeasible."""
    m, n = 41, 42                                          # vehicle 0 nominal, 40 perturbed, 1 extra target
    bounds = np.tile([[2.0, 2.0, 1.0]], (n, 1))
    moving = np.ones((n, 3), bool)
    base_s = np.tile([[2.4, 2.4, 1.2]], (n, 1))            # nominal 1.2x of its bound: 1.2 / 1.3
    base_s[1:m, 2] = np.linspace(1.2, 1.7, m - 1)          # the set's z: p95 linear = 1.675 s / 1.0 -> / 1.6
    base_o = np.zeros((n, 3))

    def one(settle=base_s, over=base_o, conv=True):
        c = np.ones((1, n), bool)
        c[0, 5] = conv
        return {"settling": settle[None].copy(), "overshoot": over[None].copy(), "converged": c}
    p95 = np.percentile(base_s[1:m, 2], 95)
    kw = dict(n_set=m, moving=moving)
    s, feas, worst, _ = score(one(), bounds, 1.0, "criteria", quantile=0.95, **kw)
    assert feas[0] and s[0] == pytest.approx(p95 / 1.6)                 # 1.047: the set's z
    assert s[0] == pytest.approx(max(v.max() for v in criteria(one(), bounds, m, moving).values()))
    cases = [((0, 0), 1.5, 1.5),            # nominal x overshoot 1.5 % -> 1.5
             ((3, 1), 6.0, 6.0 / 5.0),      # one perturbed vehicle 6 % -> max / 5
             ((m, 1), 3.0, 3.0 / 2.0)]      # the extra target 3 % -> / 2
    for (i, a), v, want in cases:
        o = base_o.copy()
        o[i, a] = v
        assert score(one(over=o), bounds, 1.0, "criteria", quantile=0.95, **kw)[0][0] == pytest.approx(want)
    o = base_o.copy()
    o[1:m, 0] = np.linspace(0.0, 3.0, m - 1)                            # p95 of the set's x overshoot > 2 %
    want = max(np.percentile(o[1:m, 0], 95) / 2.0, 3.0 / 5.0, p95 / 1.6)
    assert score(one(over=o), bounds, 1.0, "criteria", quantile=0.95, **kw)[0][0] == pytest.approx(want)
    st = base_s.copy()
    st[0, 1] = 2.0 * 1.4                                                 # nominal y 1.4x -> 1.4 / 1.3
    assert score(one(settle=st), bounds, 1.0, "criteria", quantile=0.95, **kw)[0][0] == pytest.approx(1.4 / 1.3)
    s, feas, _, _ = score(one(conv=False), bounds, 1.0, "criteria", quantile=0.95, **kw)
    assert not feas[0] and s[0] >= 1000.0


def test_score_constrains_the_extra_targets_and_ignores_their_still_axes():
    """n_set=2 vehicles of the set + 1 extra target (x still): the extra vehicle's overshoot is held to
    max_overshoot_targets_pct, its still axis (NaN settling / overshoot) is ignored, and objective population adds
    its mean settling / own bound over TARGETS_GOAL."""
    from quadlink.studies.tuning import NOMINAL_GOAL, TARGETS_GOAL
    bounds = np.array([[2.0, 2.0, 1.0], [2.0, 2.0, 1.0], [0.0, 1.5, 1.0]])
    moving = np.array([[True] * 3, [True] * 3, [False, True, True]])
    settle = np.array([[[2.4, 2.4, 1.2], [2.4, 2.4, 1.2], [np.nan, 4.5, 1.2]]])
    over = np.array([[[0.5] * 3, [0.5] * 3, [np.nan, 3.0, 0.5]]])
    ev = {"settling": settle, "overshoot": over, "converged": np.ones((1, 3), bool)}
    kw = dict(n_set=2, moving=moving)
    s, feas, worst, _ = score(ev, bounds, 1.0, "settling", **kw)
    assert not feas[0] and s[0] == pytest.approx(1000.0 + 2.0)          # only the y excess 3 - 1 counts
    s, feas, worst, _ = score(ev, bounds, 1.0, "settling", max_overshoot_targets_pct=3.5, **kw)
    assert feas[0] and worst[0] == pytest.approx(3.0)                   # 4.5 / 1.5, the target's own bound
    s, feas, worst, _ = score(ev, bounds, 1.0, "population", max_overshoot_targets_pct=3.5, **kw)
    assert feas[0] and worst[0] == pytest.approx(max(1.2 / NOMINAL_GOAL, 3.0 / TARGETS_GOAL))
    # without n_set the extra vehicle is a member of the set and its 3 % is held to the set's bound
    assert not score(ev, bounds, 1.0, "settling", max_overshoot_set_pct=2.0, moving=moving)[1][0]


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_the_objective_sees_the_overshoot_flown_on_an_extra_target():
    """TuneSet.targets: the nominal vehicle flown to (4, 0, -8) (y still) in the tuning batch overshoots exactly as
    it does flown alone by simulate_batch, and that overshoot, above the targets' bound, is what makes the score
    infeasible (tuned.toml, tuned on [10,10,10] alone, overshoots this descent by tens of %)."""
    from quadlink.sim.batch import simulate_batch
    g = load_gains("tuned")
    sc = Scenario(AF, g, vary=(("mass", 0.2),), duration_s=6.0, seed=3)
    ts = TuneSet(sc, 2, ((4.0, 0.0, -8.0),))
    th = theta_of(g, SPACE)[None]
    ev = evaluate_chunk((ts, th, 6.0))
    alone = simulate_batch(AF, gains_of(g, th[0]), (4.0, 0.0, -8.0), 6.0, model=AF, hold_s=sc.hold_s)
    got = ev["overshoot"][0, 2]
    want = np.array([alone.overshoot_pct[a][0] for a in "xyz"])
    np.testing.assert_allclose(got, want, rtol=1e-9)                   # NaN on the still y axis in both
    assert np.isnan(want[1])
    want = np.nan_to_num(want)
    worst_os = float(want.max())
    assert worst_os > 5.0
    lim = worst_os / 2.0
    s, feas, _, _ = score(ev, ts.bounds(), 100.0, "settling", n_set=2, moving=ts.moving(),
                          max_overshoot_targets_pct=lim)
    n_fail = int((~ev["converged"][0]).sum())
    assert not feas[0] and s[0] == pytest.approx(1000.0 + 10.0 * n_fail + np.maximum(want - lim, 0.0).sum())
    s2, feas2, _, _ = score(ev, ts.bounds(), 100.0, "settling", n_set=2, moving=ts.moving(),
                            max_overshoot_targets_pct=2.0 * worst_os)
    assert feas2[0] == bool(ev["converged"][0].all())
    with pytest.raises(ValueError, match="target"):
        TuneSet(sc, 2, ((0.0, 0.0, 0.0),))


@pytest.mark.parametrize("law", ["eso", "st-eso", "integral"])
def test_the_reference_budget_is_in_the_robust_laws_search_space(law):
    """issue 10 item 2: the reserve split is tunable -- `quadlink tune` searches the budget fields for every robust
    law (not the paper law's reproduction), each box corner is a valid gains set, and a round trip keeps the values
    inside the box (the defaults' among them)."""
    from quadlink.core.params import load_gains
    from quadlink.studies.tuning import BUDGET_SPACE, space_for
    space = space_for(law)
    names = {f for _n, flds, _lo, _hi in space for f in flds}
    assert {f for _n, flds, _lo, _hi in BUDGET_SPACE for f in flds} <= names
    assert not {f for _n, flds, _lo, _hi in BUDGET_SPACE for f in flds} & \
        {f for _n, flds, _lo, _hi in space_for("paper") for f in flds}
    base = load_gains("robust").replace(law=law)
    th = theta_of(base, space)
    for corner in (-100.0, 100.0):                    # every field at its low / high edge: still valid gains
        gains_of(base, th + corner, space)
    back = gains_of(base, th, space)
    for _n, flds, lo, hi in BUDGET_SPACE:
        for f in flds:
            assert getattr(back, f) == pytest.approx(min(max(_value(base, f), lo), hi), rel=1e-12), f
