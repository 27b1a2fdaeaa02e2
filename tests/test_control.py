"""The corrected sliding-mode cascade: Lyapunov decrease, the paper's printed laws failing the way the errata
say, x/y symmetry, limits respected, and the Table I requirements of issue 2."""
import math

import numpy as np
import pytest

from quadlink.analysis import bangbang
from quadlink.control import smc
from quadlink.control.controller import AsPrintedSMC, SMCController
from quadlink.control.reference import MovingAverage, PlanarShaper, StepShaper
from quadlink.analysis.metrics import PAPER_TABLE_I, sim_metrics, sign_flips_per_s
from quadlink.core.mixer import mix
from quadlink.core.model import PHI, P, PSI, THETA, coefficients, hover_state, rk4_steps
from quadlink.core.ops import ARRAY
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.closedloop import simulate

AF = load_airframe()
G = load_gains()
C = coefficients(AF)


# --- the Lyapunov argument (eqs 23, 28, 39; errata E20) ------------------------------------------------------
def test_V_dot_is_negative_definite_iff_4_alpha_k_exceeds_1():
    """With k_sw = 0, V_dot = -(alpha e^2 + e s + k s^2): negative definite iff 4 alpha k > 1."""
    th = np.linspace(0, 2 * np.pi, 721)
    e, s = np.cos(th), np.sin(th)
    vdot = smc.lyapunov_rate(e, s, 3.0, 0.0, 2.0, 0.0)          # the paper's alpha = 3, k2 = 2: 24 > 1
    assert vdot.max() < 0
    vdot = smc.lyapunov_rate(e, s, 0.5, 0.0, 0.3, 0.0)          # 4 * 0.5 * 0.3 = 0.6 < 1
    assert vdot.max() > 0
    # the switching term only helps: -k_sw s sign(s) = -k_sw |s| <= 0
    with_sw = smc.lyapunov_rate(e, s, 3.0, 1.0, 2.0, np.sign(s))
    without = smc.lyapunov_rate(e, s, 3.0, 0.0, 2.0, 0.0)
    assert np.all(with_sw <= without) and np.any(with_sw < without)


def test_lyapunov_rate_formula_matches_the_ideal_error_dynamics():
    """Integrate e' = -(s + alpha e), s' = -k_sw sat(s/phi) - k s and compare dV/dt with lyapunov_rate."""
    a, ksw, k, width = 3.0, 1.0, 2.0, 0.05
    e, s, dt = 0.8, -1.5, 1e-5
    for _ in range(2000):
        sw = smc.switch(s, "sat", width)
        v0 = smc.lyapunov(e, s)
        pred = smc.lyapunov_rate(e, s, a, ksw, k, sw)
        e, s = e - dt * (s + a * e), s + dt * (-ksw * sw - k * s)
        assert (smc.lyapunov(e, s) - v0) / dt == pytest.approx(pred, rel=2e-3, abs=1e-6)
        assert pred < 0


def _attitude_loop(phi0, theta0, psi0, p0=0.0, as_printed=False, function="sign", T=3.0):
    """Full model + mixer + attitude SMC regulating to zero attitude at hover thrust; returns V per tick."""
    g = G.replace(function=function)
    ctl = AsPrintedSMC(AF, g, 250.0, which="attitude") if as_printed else SMCController(AF, g, 250.0)
    x = hover_state(z_m=50.0)
    x[PHI], x[THETA], x[PSI], x[P] = phi0, theta0, psi0, p0
    ctl.start(x)
    for f in (ctl.filt_phi, ctl.filt_theta, ctl.filt_psi):   # constant reference at 0: no filter transient
        f.reset(0.0)
    vs, w = [], [AF.omega_hover_rad_s] * 4
    for _ in range(int(T * 250)):
        om = w[1] + w[3] - w[0] - w[2]
        u = ctl.update_attitude(x, om, 0.0, 0.0, 0.0, AF.weight_N)
        vs.append(ctl.lyapunov()[:3])
        w = mix(*u, C)
        x = rk4_steps(0.0, x, w, C, 1e-3, 4)
        if not all(math.isfinite(v) for v in x) or abs(x[PHI]) > 3.0:
            break
    return np.array(vs), x


@pytest.mark.parametrize("function", ["sign", "sat"])
def test_lyapunov_function_decreases_along_closed_loop_attitude_trajectories(function):
    """V = (e^2 + s^2)/2 per axis strictly decreases on the full model (discrete 250 Hz controller, RK4 plant).
    With sign() the sampled loop chatters once on the surface: |s| ~ k_sw dt, so V may then rise by at most
    about (k_sw dt)^2 per tick; with sat it decreases throughout."""
    vs, x = _attitude_loop(0.4, -0.3, 0.5, function=function)
    floor = (1.0 * (1 / 250)) ** 2 if function == "sign" else 0.0     # k1 = k3 = k5 = 1 rad/s^2
    for axis in range(3):
        v = vs[:, axis]
        assert v[0] > 0.05
        dv = np.diff(v)
        big = v[:-1] > 1e-3 * v[0]
        assert np.all(dv[big] < 0), (axis, dv[big].max())          # reaching phase and most of sliding
        assert np.all(dv <= floor + 1e-12), (axis, dv.max())
        assert v[-1] < 1e-4 * v[0]
    assert abs(x[PHI]) < 1e-3 and abs(x[THETA]) < 1e-3


def test_as_printed_attitude_law_is_only_locally_stable():
    """Errata E17: (30) as printed closes s' = (alpha1 - k2) s - k1 sign(s) = s - sign(s): it converges for
    |s2| < k1/(alpha1 - k2) = 1 rad/s and runs away beyond. The corrected law converges from both."""
    _, x = _attitude_loop(0.0, 0.0, 0.0, p0=0.5, as_printed=True)
    assert abs(x[PHI]) < 1e-2 and abs(x[P]) < 1e-2
    _, x = _attitude_loop(0.0, 0.0, 0.0, p0=1.5, as_printed=True)
    assert not (abs(x[PHI]) < 1.0)                           # rolled away (or blew up)
    _, x = _attitude_loop(0.0, 0.0, 0.0, p0=1.5, as_printed=False)
    assert abs(x[PHI]) < 1e-2 and abs(x[P]) < 1e-2


def test_as_printed_altitude_law_diverges_and_the_corrected_one_converges():
    """Errata E18: s8 = x8 - x7d_dot + alpha7 z7 is an unstable surface (z7 ~ e^{+3t} on s8 = 0); for the
    step to 10 m it starts at s8 = +30 m/s, so U1 -> 0 and the vehicle falls away from the target."""
    bad = simulate(AF, G, (0.0, 0.0, 10.0), 8.0, as_printed="altitude")
    assert bad.diverged and "diverged at t=" in bad.notes[0]
    z = bad.col("z")
    assert z[-1] < -10.0 and np.all(np.diff(z[len(z) // 4:]) < 0)       # falling ever faster
    good = simulate(AF, G, (0.0, 0.0, 10.0), 8.0, reference="step")      # same raw step, corrected laws
    assert not good.diverged and abs(good.col("z")[-1] - 10.0) < 0.01
    m = sim_metrics(bad)
    assert m["z"]["settling_time_s"] is None and m["z"]["overshoot_pct"] is None


def test_as_printed_everything_diverges_too():
    res = simulate(AF, G, (10.0, 10.0, 10.0), 20.0, as_printed=True)
    assert res.diverged and res.col("t")[-1] < 20.0


def test_as_printed_value_is_validated():
    with pytest.raises(ValueError, match="as_printed"):
        AsPrintedSMC(AF, G, 250.0, which="yes")


# --- symmetry and the Table I requirements of issue 2 -----------------------------------------------------------
def test_x_and_y_steps_are_symmetric():
    a = simulate(AF, G, (10.0, 0.0, 5.0), 8.0)
    b = simulate(AF, G, (0.0, 10.0, 5.0), 8.0)
    assert np.abs(a.col("x") - b.col("y")).max() < 0.01 * 10.0
    assert np.abs(a.col("theta") + b.col("phi")).max() < math.radians(1.0)   # pitch nose-down <-> roll left-up
    assert np.abs(a.col("z") - b.col("z")).max() < 1e-3


@pytest.fixture(scope="module")
def paper_step():
    res = simulate(AF, G, (10.0, 10.0, 10.0), 20.0)
    return res, sim_metrics(res)


def test_table_I_requirements_with_the_papers_gains(paper_step):
    res, m = paper_step
    assert not res.diverged
    for ax in "xyz":
        assert m[ax]["settling_time_s"] is not None, ax
        assert m[ax]["overshoot_pct"] <= PAPER_TABLE_I[ax]["overshoot_pct"], ax
    assert m["x"]["settling_time_s"] <= 10.0 and m["y"]["settling_time_s"] <= 10.0
    assert m["z"]["settling_time_s"] <= 3.0
    for key in ("rise_time_s", "settling_time_s"):
        assert m["x"][key] == pytest.approx(m["y"][key], rel=0.01)
    assert m["x"]["overshoot_pct"] < 2.0 and m["y"]["overshoot_pct"] < 2.0      # "a few % or less"
    assert m["peak_tilt_deg"] <= G.tilt_max_deg + 1.0


def test_nothing_beats_the_bang_bang_bound(paper_step):
    _, m = paper_step
    bb = bangbang.bounds(AF, G.tilt_max_deg, (10.0, 10.0, 10.0))
    for ax in "xyz":
        assert m[ax]["settling_time_s"] >= bb[ax]["settling_time_s"]


def test_boundary_layer_removes_the_chattering_of_sign():
    """sign() flips every tick once on the surface; sat with the gains' boundary layer does not."""
    a = simulate(AF, G, (2.0, 2.0, 2.0), 6.0)
    b = simulate(AF, G.replace(function="sat"), (2.0, 2.0, 2.0), 6.0)
    t = a.col("t")
    fa, fb = sign_flips_per_s(t, a.col("s2")), sign_flips_per_s(t, b.col("s2"))
    assert fa > 100.0 and fb < 0.1 * fa
    for r in (a, b):
        assert abs(r.col("x")[-1] - 2.0) < 0.01


def test_tilt_limit_holds_for_a_far_target():
    res = simulate(AF, G, (1000.0, 0.0, 0.0), 4.0)
    tilt = np.degrees(np.arccos(np.cos(res.col("phi")) * np.cos(res.col("theta"))))
    assert tilt.max() <= G.tilt_max_deg + 1.0
    assert abs(res.col("z")).max() < 0.5          # altitude held while leaning at the limit


def test_controller_runs_on_arrays_like_on_floats():
    n = 3
    ctl_a = SMCController(AF, G, 250.0, ops=ARRAY)
    ctl_s = SMCController(AF, G, 250.0)
    xs = hover_state()
    xa = [np.full(n, v) for v in xs]
    ctl_s.start(xs, (3.0, -2.0, 4.0), 0.2)
    ctl_a.start(xa, tuple(np.full(n, v) for v in (3.0, -2.0, 4.0)), 0.2)
    for _ in range(50):
        us = ctl_s.step(xs, 0.0)
        ua = ctl_a.step(xa, np.zeros(n))
    for i in range(4):
        np.testing.assert_allclose(ua[i], us[i], rtol=1e-12, atol=1e-12)


# --- references ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("distance", [0.1, 1.0, 10.0, 100.0, -7.0])
def test_step_shaper_respects_its_limits_and_never_overshoots(distance):
    dt, v_max, a_max = 1 / 250, 8.0, 6.0
    sh = StepShaper(v_max, a_max, dt)
    sh.reset(0.0)
    rs, vs, as_ = [], [], []
    for _ in range(int((abs(distance) / v_max + 2 * v_max / a_max + 3.0) / dt)):
        r, v, a = sh.step(distance)
        rs.append(r), vs.append(v), as_.append(a)
    rs, vs, as_ = map(np.array, (rs, vs, as_))
    assert np.abs(vs).max() <= v_max + 1e-9 and np.abs(as_).max() <= a_max + 1e-9
    assert (rs * np.sign(distance)).max() <= abs(distance) * (1 + 1e-6)
    assert rs[-1] == pytest.approx(distance, abs=1e-3 * abs(distance))
    # the moving average bounds the jerk by 2 a_max / T
    jerk = np.abs(np.diff(as_)) / dt
    assert jerk.max() <= 2 * a_max / 0.3 * 1.05


def test_planar_shaper_moves_diagonally_in_a_straight_line_within_its_limits():
    dt = 1 / 250
    sh = PlanarShaper(6.0, 6.0, dt)
    sh.reset(0.0, 0.0)
    out = np.array([sh.step(10.0, 10.0, 4.0) for _ in range(2000)])   # budget below a_max (a_brake = a_lim)
    rx, vx, ax, ry, vy, ay = out.T
    np.testing.assert_allclose(rx, ry, atol=1e-12)
    assert np.hypot(vx, vy).max() <= 6.0 + 1e-9
    assert np.hypot(ax, ay).max() <= 4.0 + 1e-9
    assert rx.max() <= 10.0 + 1e-6 and rx[-1] == pytest.approx(10.0, abs=1e-3)


def test_moving_average_is_the_mean_of_the_window():
    ma = MovingAverage(4, 0.1)
    ma.reset(0.0, 0.0)
    seq = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    for i, v in enumerate(seq):
        r, vm, a = ma.step(v, v)
    assert r == pytest.approx(np.mean(seq[-4:]))
    assert a == pytest.approx((6.0 - 2.0) / (4 * 0.1))


def test_float_fast_paths_of_the_shapers_are_bit_identical_to_the_ops_path():
    """The shapers' float paths skip the ops namespace for speed; they must give exactly the ops results
    (the batch engine compares batch vs. scalar runs to 1e-9, through sign() switching)."""
    from quadlink.core.ops import SCALAR

    class Generic(SCALAR):        # same functions, but not `SCALAR` itself: forces the generic code path
        pass

    rng = np.random.default_rng(3)
    for shaped_cls in (StepShaper, PlanarShaper):
        fast, slow = shaped_cls(6.0, 5.0, 1 / 250), shaped_cls(6.0, 5.0, 1 / 250, ops=Generic)
        for sh in (fast, slow):
            sh.reset(*([0.3, -0.2] if shaped_cls is PlanarShaper else [0.3]))
        tgt = (0.0, 0.0)
        for i in range(1500):
            if i % 300 == 0:
                tgt = (float(rng.uniform(-20, 20)), float(rng.uniform(-20, 20)))
            if shaped_cls is StepShaper:
                assert fast.step(tgt[0]) == slow.step(tgt[0])
            else:
                lim, brake = float(rng.uniform(0.5, 8.0)), float(rng.uniform(0.5, 8.0))
                assert fast.step(*tgt, lim, brake) == slow.step(*tgt, lim, brake)


@pytest.mark.parametrize("target", [(1.0, 1.0, 1.0), (-5.0, 3.0, -4.0)])
def test_short_and_mixed_sign_steps_do_not_overshoot(target):
    """The failure mode the reference design removes (docs/control.md §4): a short diagonal step whose
    horizontal braking coincides with the vertical braking overshot by ~300 % before the tilt budget,
    the moving average and the worst-case braking curve."""
    m = sim_metrics(simulate(AF, G, target, 6.0))
    for ax, d in zip("xyz", target):
        assert m[ax]["overshoot_pct"] < 2.0, (ax, m[ax])
        assert m[ax]["settling_time_s"] is not None and m[ax]["settling_time_s"] < 4.0


@pytest.mark.parametrize("function", ["sign", "sat"])
def test_altitude_lyapunov_function_decreases_in_the_full_cascade(function):
    """V8 = (z7^2 + s8^2)/2 (eq 39, corrected surface) along the full closed loop (update(): altitude, position
    and attitude laws, mixer, RK4 plant) after a kick off a hovering reference."""
    g = G.replace(function=function)
    ctl = SMCController(AF, g, 250.0)
    x = hover_state(z_m=10.0)
    ctl.start(x, (0.0, 0.0, 10.0), 0.0)          # references at rest at 10 m
    x[6], x[7] = 10.6, -0.8                      # kick: 0.6 m high, sinking at 0.8 m/s
    w, vs = [AF.omega_hover_rad_s] * 4, []
    for _ in range(int(4.0 * 250)):
        u = ctl.step(x, w[1] + w[3] - w[0] - w[2])
        vs.append(ctl.lyapunov()[3])
        w = mix(*u, C)
        x = rk4_steps(0.0, x, w, C, 1e-3, 4)
    v = np.array(vs)
    floor = (1.0 / 250) ** 2 if function == "sign" else 0.0    # k7 = 1 m/s^2, one tick of chattering
    dv = np.diff(v)
    assert np.all(dv[v[:-1] > 1e-3 * v[0]] < 0)
    assert np.all(dv <= floor + 1e-12)
    assert v[-1] < 1e-4 * v[0] and abs(x[6] - 10.0) < 1e-3


def test_yaw_target_is_reached_while_the_position_loop_works_in_the_heading_frame():
    """psi_d = 1.2 rad: the inversion rotates the horizontal demand into the heading frame, so the step is
    still flown straight, without overshoot, and the heading settles on psi_d (shortest way, wrapped)."""
    res = simulate(AF, G, (5.0, -3.0, 4.0), 6.0, yaw_rad=1.2)
    m = sim_metrics(res)
    assert abs(res.col("psi")[-1] - 1.2) < 1e-3
    for ax in "xyz":
        assert m[ax]["overshoot_pct"] < 2.0 and m[ax]["settling_time_s"] < 4.0, (ax, m[ax])
    res = simulate(AF, G, (0.0, 0.0, 1.0), 4.0, yaw_rad=3.0, x0=hover_state(psi_rad=-3.0))
    assert abs(res.col("psi")[-1] - 3.0) < 1e-3 or abs(res.col("psi")[-1] + 2 * math.pi - 3.0) < 1e-3
    assert np.abs(np.diff(res.col("psi"))).max() < 0.05           # went the short way (0.28 rad), no spin
