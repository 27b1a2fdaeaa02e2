"""The x/y feedback on the state predicted over the inner-loop lag (quadlink/offboard/lagpredict.py): the
prediction's closed forms, its exactness on a double integrator behind a pure delay, the loop it makes
(delay-free: e'' + kd e' + kp e = 0), and what `install` changes (off by default)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard import inner, lagpredict
from quadlink.offboard.config import FlyConfig
from quadlink.offboard.lagpredict import PredictedReference, XYLagPredictor, thrust_accel

DT = 0.004


def test_displacement_closed_forms():
    H = 0.2
    p = XYLagPredictor(H)
    p.record(0.0, 2.0, -1.0)                       # one command over the whole horizon: a H^2 / 2, a H
    dx, dvx, dy, dvy = p.displacement(1.0)
    assert (dx, dvx) == pytest.approx((2.0 * H * H / 2, 2.0 * H))
    assert (dy, dvy) == pytest.approx((-1.0 * H * H / 2, -1.0 * H))
    p = XYLagPredictor(H)
    p.record(0.0, 0.0, 0.0)
    p.record(0.93, 3.0, 0.0)                       # from t - tau on: a tau^2 / 2 (it acts over tau), a tau
    tau = 1.0 - 0.93
    dx, dvx, _, _ = p.displacement(1.0)
    assert (dx, dvx) == pytest.approx((3.0 * tau * tau / 2, 3.0 * tau))
    p = XYLagPredictor(H)
    p.record(0.0, 1.5, 0.0)
    p.record(0.95, 0.0, 0.0)                       # until t - tau: the oldest acts longest, a (H^2 - tau^2) / 2
    tau = 0.05
    dx, dvx, _, _ = p.displacement(1.0)
    assert (dx, dvx) == pytest.approx((1.5 * (H * H - tau * tau) / 2, 1.5 * (H - tau)))
    p = XYLagPredictor(H)
    p.record(0.95, 1.0, 0.0)                       # before the first command the first is taken as in force
    assert p.displacement(1.0)[:2] == pytest.approx((H * H / 2, H))
    assert XYLagPredictor(0.0).displacement(1.0) == (0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="horizon_s"):
        XYLagPredictor(-0.1)


def _delayed_double_integrator(n_lag: int, accel_of, n: int, x0=(0.0, 0.0)):
    """x'' = a(t - n_lag dt), a held over each tick (exact steps); accel_of(k, x, v, pred) picks tick k's command."""
    p = XYLagPredictor(n_lag * DT)
    x, v = x0
    pipe = [0.0] * n_lag
    xs, preds = [], []
    for k in range(n):
        t = k * DT
        st = [0.0] * 12
        st[8], st[9], st[10], st[11] = x, v, 0.0, 0.0
        p.observe(t, st)
        sx, svx, _, _ = p.shift()
        preds.append((x + sx, v + svx))
        a = accel_of(k, x + sx, v + svx)
        p.record(t, a, 0.0)
        pipe.append(a)
        a_now = pipe.pop(0)
        x, v = x + v * DT + 0.5 * a_now * DT * DT, v + a_now * DT
        xs.append((x, v))
    return np.array(xs), np.array(preds)


def test_prediction_is_the_state_a_pure_delay_later():
    """On x'' = a(t - L) the prediction at t is x(t + L), v(t + L) exactly, for any commands (random here)."""
    rng = np.random.default_rng(5)
    cmds = rng.uniform(-3.0, 3.0, 400)
    n_lag = 58                                          # 0.232 s, PX4's attitude output lag in ticks
    xs, preds = _delayed_double_integrator(n_lag, lambda k, x, v: cmds[k], 400, x0=(0.3, -0.2))
    # xs[k] is the state at (k + 1) dt; preds[k] the prediction at k dt for k dt + L = (k + n_lag) dt
    for k in range(n_lag + 5, 300):
        assert preds[k][0] == pytest.approx(xs[k + n_lag - 1][0], abs=1e-9)
        assert preds[k][1] == pytest.approx(xs[k + n_lag - 1][1], abs=1e-9)


def test_the_loop_on_the_prediction_has_no_delay():
    """A PD on the prediction behind a 0.232 s delay: the prediction's error decays as e'' + kd e' + kp e = 0
    (poles -3.75, -5 /s here: sigma 2.5 on robust_inner's 1.5 and 2.0), which the same PD on the measured state
    cannot do (it is unstable with this delay)."""
    kp, kd = 3.75 * 5.0, 3.75 + 5.0
    n_lag, n = 58, 1000
    xs, preds = _delayed_double_integrator(n_lag, lambda k, x, v: -(kd * v + kp * x), n, x0=(0.5, 0.0))
    t = np.arange(n) * DT
    # from the first tick whose whole horizon holds this loop's commands, the prediction is the same PD on a
    # delay-free double integrator (same exact steps), to rounding ...
    k0 = n_lag
    x, v = preds[k0]
    for k in range(k0, n):
        assert preds[k] == pytest.approx((x, v), abs=1e-9)
        a = -(kd * v + kp * x)
        x, v = x + v * DT + 0.5 * a * DT * DT, v + a * DT
    # ... whose decay is the continuous closed form with the poles -3.75, -5 /s (within the 4 ms steps' error)
    e0, de0 = preds[k0]
    p1, p2 = -3.75, -5.0
    c2 = (de0 - p1 * e0) / (p2 - p1)
    tt = t[k0:] - t[k0]
    closed = (e0 - c2) * np.exp(p1 * tt) + c2 * np.exp(p2 * tt)
    assert np.max(np.abs(preds[k0:, 0] - closed)) < 0.005 * 0.5
    assert abs(xs[-1][0]) < 1e-5
    # the same PD on the measured state (no prediction) grows: the delay's phase
    x, v, pipe = 0.5, 0.0, [0.0] * n_lag
    for _ in range(n):
        pipe.append(-(kd * v + kp * x))
        a = pipe.pop(0)
        x, v = x + v * DT + 0.5 * a * DT * DT, v + a * DT
    assert abs(x) > 1.0


def test_thrust_accel_is_the_model_rows():
    f = 9.81
    assert thrust_accel(0.0, 0.0, 0.3, f) == pytest.approx((0.0, 0.0), abs=1e-15)
    ax, ay = thrust_accel(0.0, 0.2, 0.0, f)                    # pitch forward: +x
    assert (ax, ay) == pytest.approx((f * math.sin(0.2), 0.0))
    ax, ay = thrust_accel(0.1, 0.0, 0.0, f)                    # roll right: -y (paper frame, y left)
    assert (ax, ay) == pytest.approx((0.0, -f * math.sin(0.1)))
    ax, ay = thrust_accel(0.0, 0.2, math.pi / 2, f)            # the heading turns it
    assert (ax, ay) == pytest.approx((0.0, f * math.sin(0.2)), abs=1e-12)


class _Lagged:
    """A stand-in LaggedReference: delayed (r, v) out, the undelayed in lead_xy."""

    def __init__(self):
        self.lead_xy = (1.0, 0.5, -2.0, 0.25)
        self.lag_s = 0.1

    def step(self, *a):
        return 0.7, 0.4, 0.3, -1.6, 0.2, -0.1

    def stages(self):
        return "stages"


def test_predicted_reference_makes_the_law_see_the_prediction():
    p = XYLagPredictor(0.1)
    st = [0.0] * 12
    st[8], st[9], st[10], st[11] = 0.2, 0.3, -0.5, -0.1
    p.record(0.0, 1.0, 2.0)
    p.observe(1.0, st)
    ref = PredictedReference(_Lagged(), p)
    rx, vx, ax, ry, vy, ay = ref.step(0.0, 0.0, 1.0, 1.0)
    xp, vxp = 0.2 + 0.3 * 0.1 + 1.0 * 0.01 / 2, 0.3 + 1.0 * 0.1
    yp, vyp = -0.5 - 0.1 * 0.1 + 2.0 * 0.01 / 2, -0.1 + 2.0 * 0.1
    # the law's e = r~ - x, e' = v~ - v are the undelayed reference minus the prediction
    assert (rx - st[8], vx - st[9]) == pytest.approx((1.0 - xp, 0.5 - vxp))
    assert (ry - st[10], vy - st[11]) == pytest.approx((-2.0 - yp, 0.25 - vyp))
    assert (ax, ay) == (0.3, -0.1)                 # the feed-forward as the wrapped reference gives it
    assert ref.stages() == "stages" and ref.lag_s == 0.1


def test_install_is_off_by_default_and_replaces_the_phase_margin_cut():
    assert FlyConfig().xy_predictor == 0.0
    af, g = load_airframe(), load_gains("robust_inner")
    ctl = SMCController(af, g, 250.0, output="attitude")
    resp = inner.InnerResponse(tau_att_s=1 / 6.5, tau_rate_s=0.03, kind="px4")
    ad = inner.adapt_outer_loop(ctl, g, resp, "attitude")
    assert ad.xy_gain_scale < 1.0                  # the cut the predictor replaces
    ad2 = lagpredict.install(ctl, g, ad, 2.5)
    assert ad2.xy_gain_scale == 2.5
    assert ctl.gains.alpha_xy_1_s == pytest.approx(2.5 * g.alpha_xy_1_s)
    assert ctl.gains.k_linear_xy_1_s == pytest.approx(2.5 * g.k_linear_xy_1_s)
    assert ctl.shape_xy.predictor.horizon_s == pytest.approx(ctl.shape_xy.lag_s)
    assert ctl.shape_xy.lag_s == pytest.approx(ad.reference_lag_s, abs=DT)
    with pytest.raises(ValueError, match="sigma"):
        lagpredict.install(ctl, g, ad, 0.0)
