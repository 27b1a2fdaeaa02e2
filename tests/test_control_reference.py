"""The reference envelope as gains: envelope_fraction, accel_max_z_down_m_s2, jerk_filter_s ([reference]).

They were module constants of quadlink.control (0.8, the symmetric accel_max_z_m_s2, 0.3 s); the defaults
must reproduce that behaviour exactly, and each field must act as its name says, on floats and arrays."""
import dataclasses

import numpy as np
import pytest

from quadlink.sim.batch import Stacked, simulate_batch
from quadlink.control.reference import MovingAverage, StepShaper
from quadlink.analysis.metrics import sim_metrics
from quadlink.core.ops import SCALAR
from quadlink.core.params import ParamError, from_mapping, load_airframe, load_gains, to_mapping
from quadlink.sim.closedloop import simulate

AF, G = load_airframe(), load_gains()


def _settling(gains, target=(10.0, 10.0, 10.0), duration=8.0):
    m = sim_metrics(simulate(AF, gains, target, duration))
    return {a: (m[a]["settling_time_s"], m[a]["overshoot_pct"]) for a in "xyz"}


def test_defaults_are_the_former_constants_and_a_file_without_them_flies_identically():
    d = {f.name: f.default for f in dataclasses.fields(G)}
    assert (d["envelope_fraction"], d["accel_max_z_down_m_s2"], d["jerk_filter_s"]) == (0.8, 0.0, 0.3)
    # the bundled paper.toml sets them explicitly, to the same values
    assert (G.envelope_fraction, G.accel_max_z_down_m_s2, G.jerk_filter_s) == (0.8, 0.0, 0.3)
    doc = to_mapping(G)
    for k in ("envelope_fraction", "accel_max_z_down_m_s2", "jerk_filter_s"):
        del doc["reference"][k]
    old_style = from_mapping(type(G), doc, "test")
    assert old_style == G
    # 0 = symmetric: an explicit down limit equal to the up limit is the same controller, bit for bit
    a = simulate(AF, G, (3.0, -2.0, 5.0), 3.0).log
    b = simulate(AF, G.replace(accel_max_z_down_m_s2=G.accel_max_z_m_s2), (3.0, -2.0, 5.0), 3.0).log
    np.testing.assert_array_equal(a, b)


def test_fields_are_validated_by_name():
    for kw, needle in (({"envelope_fraction": 0.0}, "envelope_fraction"), ({"envelope_fraction": 1.2}, "(0, 1]"),
                       ({"accel_max_z_down_m_s2": -1.0}, "accel_max_z_down_m_s2"),
                       ({"jerk_filter_s": -0.1}, "jerk_filter_s")):
        with pytest.raises(ParamError, match=needle.replace("(", r"\(").replace("]", r"\]")):
            G.replace(**kw)


def test_a_larger_down_acceleration_limit_shortens_z_settling():
    """A climb brakes at -accel_max_z_down_m_s2: the bound brakes at g (rotors off), so 8 instead of the
    symmetric 6 m/s^2 stops sooner -- without overshoot."""
    base = _settling(G, (0.0, 0.0, 10.0))["z"]
    fast = _settling(G.replace(accel_max_z_down_m_s2=8.0), (0.0, 0.0, 10.0))["z"]
    assert fast[0] < base[0] - 0.08, (fast, base)
    assert fast[1] < 0.5


def test_asymmetric_step_shaper_respects_each_limit_and_never_overshoots():
    dt = 1 / 250
    for target in (10.0, -10.0):
        sh = StepShaper(8.0, 6.0, dt, a_max_neg=9.0)
        sh.reset(0.0)
        out = np.array([(sh.step(target), sh.a)[1] for _ in range(1500)])
        raw_a = out
        assert raw_a.max() <= 6.0 + 1e-9 and raw_a.min() >= -9.0 - 1e-9
        assert raw_a.min() < -8.9 and raw_a.max() > 5.9            # both limits are used
        assert sh.r == pytest.approx(target, abs=1e-3)
    # the up move brakes harder than it accelerates: shorter than the symmetric shaper
    def arrival(a_neg):
        sh = StepShaper(8.0, 6.0, dt, a_max_neg=a_neg)
        sh.reset(0.0)
        for i in range(2000):
            r, _, _ = sh.step(10.0)
            if abs(r - 10.0) < 0.2:
                return i * dt
    assert arrival(9.0) < arrival(6.0) - 0.05


def test_asymmetric_step_shaper_float_path_is_bit_identical_to_the_ops_path():
    class Generic(SCALAR):
        pass

    rng = np.random.default_rng(5)
    fast = StepShaper(7.0, 5.0, 1 / 250, a_max_neg=8.5)
    slow = StepShaper(7.0, 5.0, 1 / 250, ops=Generic, a_max_neg=8.5)
    fast.reset(0.3), slow.reset(0.3)
    tgt = 0.0
    for i in range(1500):
        if i % 300 == 0:
            tgt = float(rng.uniform(-20, 20))
        assert fast.step(tgt) == slow.step(tgt)


def test_a_larger_envelope_fraction_and_a_shorter_jerk_filter_speed_up_x_y():
    base = _settling(G)
    wide = _settling(G.replace(envelope_fraction=0.95))
    short = _settling(G.replace(jerk_filter_s=0.1))
    for a in "xy":
        assert wide[a][0] < base[a][0] - 0.1, (wide, base)
        assert short[a][0] < base[a][0] - 0.05, (short, base)
    assert short["z"][0] < base["z"][0]


def test_jerk_filter_bounds_the_reference_jerk_by_2_a_over_T():
    dt = 1 / 250
    for T in (0.1, 0.5):
        sh = StepShaper(8.0, 6.0, dt, smooth_s=T)
        sh.reset(0.0)
        a = np.array([sh.step(10.0)[2] for _ in range(1500)])
        assert np.abs(np.diff(a)).max() / dt <= 2 * 6.0 / T * 1.05


def test_per_vehicle_reference_fields_in_one_batch_match_each_scalar_run():
    """envelope_fraction, accel_max_z_down_m_s2 and jerk_filter_s (per-vehicle moving-average windows) may
    all differ per vehicle: each column of the batch log is that vehicle's scalar run."""
    gs = [G.replace(function="sat"), G.replace(function="sat", envelope_fraction=0.95),
          G.replace(function="sat", accel_max_z_down_m_s2=8.0),
          G.replace(function="sat", envelope_fraction=0.6, accel_max_z_down_m_s2=4.0, jerk_filter_s=0.1),
          G.replace(function="sat", jerk_filter_s=0.45)]
    res = simulate_batch(Stacked.broadcast(AF, len(gs)), Stacked.of(gs), (10.0, 10.0, 10.0), 2.0, record=True)
    for i, g in enumerate(gs):
        log = simulate(AF, g, (10.0, 10.0, 10.0), 2.0).log
        np.testing.assert_allclose(res.log[:, :, i], log, rtol=0, atol=1e-9)
    mixed = [G.replace(function="sat"), G.replace(function="sat", jerk_filter_s=0.0)]
    with pytest.raises(ValueError, match="jerk_filter_s"):
        simulate_batch(Stacked.broadcast(AF, 2), Stacked.of(mixed), (10.0, 10.0, 10.0), 0.1)


def test_per_vehicle_moving_average_equals_one_per_vehicle():
    rng = np.random.default_rng(2)
    ns = np.array([1, 3, 7, 7, 2])
    ma = MovingAverage(ns, 0.01)
    singles = [MovingAverage(int(n), 0.01) for n in ns]
    r0 = rng.normal(size=ns.size)
    ma.reset(r0, 0.5 * r0)
    for k, s in enumerate(singles):
        s.reset(float(r0[k]), float(0.5 * r0[k]))
    for _ in range(40):
        r, v = rng.normal(size=ns.size), rng.normal(size=ns.size)
        out = ma.step(r, v)
        for k, s in enumerate(singles):
            assert tuple(float(o[k]) for o in out) == s.step(float(r[k]), float(v[k]))
