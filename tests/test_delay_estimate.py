"""quadlink.offboard.delayest (fly --estimator-latency-ms auto): the estimate's delay identified from the setpoints sent
and the samples that answer them, on synthetic signals -- a vehicle that is exactly the Predictor's inner-loop model,
fed known setpoints, its samples reported a known delay late."""
from __future__ import annotations

import math
import random

import pytest

from quadlink.core.model import VZ
from quadlink.offboard.delayest import TAU_MAX_S, DelayEstimator
from quadlink.offboard.inner import InnerResponse
from quadlink.offboard.predict import Predictor

FRAME_S = 0.004            # the lockstep frames (250 Hz)
SIM_S = 0.0005             # the synthetic vehicle's integration step


def _fly(output: str, delay_s: float, duration_s: float = 3.0, amp: float = 0.15, noise_rad_s: float = 0.0,
         seed: int = 1, initial_s: float = 0.0, stop_s: float = math.inf):
    """Setpoints (two sines per axis; amp [rad] or [rad/s]) through the model's roll/pitch response, each frame's
    sample the vehicle delay_s [s] before its stamp (+ white noise on the rates); from stop_s [s] on the setpoints
    are 0 (the vehicle settles); returns the estimator."""
    resp = InnerResponse(tau_att_s=0.15, tau_rate_s=0.05, kind="px4")
    pred = Predictor(resp, 1.0, 9.81, output)
    est = DelayEstimator(pred, initial_s)
    rng = random.Random(seed)
    rates = output == "rates"
    hist = []                                   # (t, phi, p, theta, q) of the true vehicle every SIM_S
    x = [0.0, 0.0, 0.0, 0.0]
    t = 0.0
    n_frames = int(round(duration_s / FRAME_S))
    sub = int(round(FRAME_S / SIM_S))
    for k in range(n_frames):
        tk = k * FRAME_S
        if tk >= stop_s:
            amp = 0.0
        sp = (amp * (math.sin(2 * math.pi * 0.9 * tk) + 0.5 * math.sin(2 * math.pi * 2.3 * tk + 1.0)),
              amp * (math.sin(2 * math.pi * 0.6 * tk + 0.4) + 0.5 * math.sin(2 * math.pi * 1.7 * tk)), 0.0)
        # the sample stamped tk: the true state delay_s earlier (the newest one at least that old)
        want = tk - delay_s
        row = next((r for r in reversed(hist) if r[0] <= want + 1e-9), None) if hist else None
        if row is not None:
            st = [0.0] * 12
            st[0], st[1], st[2], st[3] = row[1], row[2] + rng.gauss(0.0, noise_rad_s), row[3], \
                row[4] + rng.gauss(0.0, noise_rad_s)
            est.observe(tk, st)
        pred.record(tk, sp, 9.81)
        for _ in range(sub):
            hist.append((t, *x))
            for i, u in ((0, sp[0]), (2, sp[1])):
                a, w = x[i], x[i + 1]
                dw = (u - w) / resp.tau_rate_s if rates else ((u - a) / resp.tau_att_s - w) / resp.tau_rate_s
                x[i] += w * SIM_S
                x[i + 1] += dw * SIM_S
            t += SIM_S
        if len(hist) > 2000:
            del hist[:1000]
    return est


@pytest.mark.parametrize("output", ["attitude", "rates"])
@pytest.mark.parametrize("delay_ms", [30.0, 60.0, 110.0])
def test_a_known_delay_is_recovered_within_a_few_ms(output, delay_ms):
    est = _fly(output, delay_ms / 1e3)
    assert est.n_accepted > 0
    assert est.estimate_s == pytest.approx(delay_ms / 1e3, abs=0.004)
    assert est.pred.sample_delay_s == est.estimate_s          # what the Predictor propagates with


@pytest.mark.parametrize("output", ["attitude", "rates"])
def test_no_delay_reads_about_zero(output):
    est = _fly(output, 0.0)
    assert est.n_accepted > 0
    assert 0.0 <= est.estimate_s <= 0.003


def test_noisy_rates_still_find_the_delay():
    """0.02 rad/s of white noise on the rates (~1.1 deg/s, a gyro's): within 6 ms."""
    est = _fly("rates", 0.04, noise_rad_s=0.02, duration_s=4.0)
    assert est.estimate_s == pytest.approx(0.04, abs=0.006)


def test_no_excitation_holds_the_start_value():
    """Setpoints that do not move (a hover): nothing is learned, the estimate stays where it started."""
    for start in (0.0, 0.025):
        est = _fly("attitude", 0.05, amp=0.0, initial_s=start)
        assert est.n_accepted == 0
        assert est.estimate_s == start and est.pred.sample_delay_s == start


def test_the_estimate_is_held_when_the_excitation_stops():
    """2 s of motion, then 3 s of still setpoints: the vehicle settles, the estimate stays."""
    moving = _fly("rates", 0.05, duration_s=2.0)
    assert moving.estimate_s == pytest.approx(0.05, abs=0.004)
    est = _fly("rates", 0.05, duration_s=5.0, stop_s=2.0)
    assert est.estimate_s == pytest.approx(moving.estimate_s, abs=0.004)


def test_a_delay_beyond_the_range_is_bounded():
    est = _fly("rates", 0.3)
    assert 0.0 <= est.estimate_s <= TAU_MAX_S


def test_nan_samples_are_ignored_and_the_estimate_is_never_nan():
    est = _fly("rates", 0.03, duration_s=2.0)
    before = est.estimate_s
    st = [math.nan] * 12
    for k in range(50):
        est.observe(2.0 + k * FRAME_S, st)
    assert math.isfinite(est.estimate_s) and est.estimate_s == before
    d = est.as_dict()
    assert d["mode"] == "auto" and math.isfinite(d["estimate_s"])


def test_the_start_value_is_bounded():
    pred = Predictor(InnerResponse(), 1.0, 9.81, "rates")
    for bad in (-0.01, math.nan, TAU_MAX_S + 0.01):
        with pytest.raises(ValueError):
            DelayEstimator(pred, bad)


def test_fly_takes_auto_or_a_number():
    import argparse

    from quadlink.cli import fly
    p = argparse.ArgumentParser()
    fly.add_arguments(p)
    tgt = ["--target", "0", "0", "-3"]
    cfg = fly.config_from_args(p.parse_args(tgt + ["--estimator-latency-ms", "auto"]))
    assert cfg.estimator_latency_auto and cfg.estimator_latency_s == 0.0
    cfg = fly.config_from_args(p.parse_args(tgt + ["--estimator-latency-ms", "30"]))
    assert not cfg.estimator_latency_auto and cfg.estimator_latency_s == pytest.approx(0.03)
    assert not fly.config_from_args(p.parse_args(tgt)).estimator_latency_auto
    with pytest.raises(SystemExit):
        p.parse_args(["--estimator-latency-ms", "soon"])


def _climb(delay_s: float, thrust_scale: float = 1.0, duration_s: float = 3.0):
    """A vehicle that only climbs and sinks: thrust setpoints [N] around hover, through the motor lag, thrust_scale x
    what was asked (a hover throttle off by that much); roll and pitch stay 0. Returns the estimator."""
    resp = InnerResponse(tau_att_s=0.15, tau_rate_s=0.05, tau_thrust_s=0.03, kind="px4")
    m, g = 1.2, 9.81
    pred = Predictor(resp, m, g, "attitude")
    est = DelayEstimator(pred)
    hist = []
    f, vz, t = m * g, 0.0, 0.0
    sub = int(round(FRAME_S / SIM_S))
    for k in range(int(round(duration_s / FRAME_S))):
        tk = k * FRAME_S
        u = m * g * (1.0 + 0.3 * math.sin(2 * math.pi * 0.8 * tk) + 0.15 * math.sin(2 * math.pi * 2.1 * tk + 0.5))
        want = tk - delay_s
        row = next((r for r in reversed(hist) if r[0] <= want + 1e-9), None) if hist else None
        if row is not None:
            st = [0.0] * 12
            st[VZ] = row[1]
            est.observe(tk, st)
        pred.record(tk, (0.0, 0.0, 0.0), u)
        for _ in range(sub):
            hist.append((t, vz))
            f += (u - f) * SIM_S / resp.tau_thrust_s
            vz += (thrust_scale * f / m - g) * SIM_S
            t += SIM_S
        if len(hist) > 2000:
            del hist[:1000]
    return est


@pytest.mark.parametrize("delay_ms", [0.0, 30.0, 60.0])
def test_a_pure_climb_finds_the_delay_from_the_vertical_speed(delay_ms):
    est = _climb(delay_ms / 1e3)
    assert est.n_accepted > 0
    assert est.estimate_s == pytest.approx(delay_ms / 1e3, abs=0.004)


def test_a_wrong_thrust_scale_does_not_read_as_delay():
    """The vehicle gives 8 % more thrust than the setpoints say (a constant acceleration error): still within 6 ms."""
    est = _climb(0.04, thrust_scale=1.08)
    assert est.estimate_s == pytest.approx(0.04, abs=0.006)
