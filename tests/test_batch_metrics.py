"""The batch engine's streaming metrics are quadlink.analysis.metrics' definitions, computed without a log."""
import dataclasses
import math

import numpy as np
import pytest

from quadlink.analysis import metrics
from quadlink.sim.batch import AXES, Stacked, simulate_batch
from quadlink.analysis.batch_metrics import StepStream
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.closedloop import simulate

AF, G = load_airframe(), load_gains()


def _stream(t, y, target, band=0.02):
    s = StepStream(np.array([y[0]]), np.array([target]), band, t[1] - t[0])
    for i, v in enumerate(y):
        s.update(i, np.array([v]))
    return {k: v[0] for k, v in s.result().items()}


def test_first_order_step_has_the_textbook_rise_and_settling():
    tau = 0.7
    t = np.arange(0, 8, 0.001)
    r = _stream(t, 5.0 * (1 - np.exp(-t / tau)), 5.0)
    assert r["rise_s"] == pytest.approx(tau * math.log(9), abs=1e-6)
    assert r["settling_s"] == pytest.approx(tau * math.log(50), abs=1e-6)
    assert r["overshoot_pct"] == 0.0


def test_underdamped_second_order_overshoot_and_never_settling_when_cut_short():
    zeta, wn = 0.3, 4.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = np.arange(0, 10, 0.001)
    y = -2.0 * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    r = _stream(t, y, -2.0)                      # a negative step: overshoot is measured in its direction
    assert r["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-4)
    assert math.isnan(_stream(t[:1500], y[:1500], -2.0)["settling_s"])   # still ringing at 1.5 s


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
@pytest.mark.parametrize("duration", [3.0, 9.0])
def test_batch_metrics_equal_quadlink_metrics_on_the_scalar_log(duration):
    """Same vehicles, same definitions: streaming batch metrics == quadlink.analysis.metrics.sim_metrics of the
    scalar run (rise, overshoot, settling incl. 'never' at 3 s, chattering, peak tilt)."""
    afs = [AF, dataclasses.replace(AF, mass_kg=0.8), dataclasses.replace(AF, iyy_kg_m2=9e-3)]
    gs = [G, G.replace(k_linear_z_1_s=4.0), G.replace(alpha_xy_1_s=2.0)]
    target = (6.0, -3.0, 4.0)
    res = simulate_batch(Stacked.of(afs), Stacked.of(gs), target, duration)
    never = 0
    for i, (af, g) in enumerate(zip(afs, gs)):
        m = metrics.sim_metrics(simulate(af, g, target, duration))
        for a in AXES:
            for key, got in (("rise_time_s", res.rise_s[a][i]), ("overshoot_pct", res.overshoot_pct[a][i]),
                             ("settling_time_s", res.settling_s[a][i])):
                want = m[a][key]
                if want is None:
                    never += 1
                    assert math.isnan(got), (i, a, key)
                else:
                    assert got == pytest.approx(want, rel=1e-9, abs=1e-9), (i, a, key)
        ch = m["chattering"]
        for k, name in enumerate(("s2_roll", "s4_pitch", "s6_yaw", "s8_z", "s_x", "s_y")):
            assert res.sign_flips_per_s[i, k] == pytest.approx(ch["sign_flips_per_s"][name], rel=1e-9, abs=1e-9)
        for k in range(4):
            assert res.dudt_rms[i, k] == pytest.approx(ch["rms_dU_dt"][f"U{k + 1}"], rel=1e-7)
        assert res.max_tilt_deg[i] == pytest.approx(m["peak_tilt_deg"], rel=1e-9)
    if duration < 5:
        assert never > 0                         # the short run really exercises "never settles"
    else:
        assert res.converged.all()
