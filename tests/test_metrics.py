"""Step metrics against closed-form responses, chattering figures, the bang-bang bound, the Table I formatter."""
import math

import numpy as np
import pytest

from quadlink.analysis import bangbang
from quadlink.analysis.metrics import (PAPER_TABLE_I, format_table, format_table_markdown, rms_rate, sign_flips_per_s,
                              step_metrics)
from quadlink.core.params import load_airframe

T = np.linspace(0.0, 20.0, 20001)


def test_first_order_response():
    tau = 0.7
    y = 10.0 * (1.0 - np.exp(-T / tau))
    m = step_metrics(T, y, 10.0)
    assert m["rise_time_s"] == pytest.approx(tau * math.log(9.0), abs=2e-3)
    assert m["settling_time_s"] == pytest.approx(tau * math.log(50.0), abs=2e-3)
    assert m["overshoot_pct"] == 0.0


def test_second_order_overshoot_and_settling():
    zeta, wn = 0.3, 2.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    phi = math.acos(zeta)
    y = 5.0 - 5.0 * np.exp(-zeta * wn * T) * np.sin(wd * T + phi) / math.sqrt(1 - zeta ** 2)
    m = step_metrics(T, y, 5.0)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-4)
    assert m["peak_time_s"] == pytest.approx(math.pi / wd, abs=2e-3)
    # the last exit from the 2 % band, checked by brute force on a finer grid
    tf = np.linspace(0, 20, 400001)
    yf = 5.0 - 5.0 * np.exp(-zeta * wn * tf) * np.sin(wd * tf + phi) / math.sqrt(1 - zeta ** 2)
    out = np.flatnonzero(np.abs(yf - 5.0) > 0.1)
    assert m["settling_time_s"] == pytest.approx(tf[out[-1]], abs=2e-3)


def test_negative_step_and_nonzero_start():
    y = 3.0 - 8.0 * (1.0 - np.exp(-T))            # 3 -> -5
    m = step_metrics(T, y, -5.0)
    assert m["rise_time_s"] == pytest.approx(math.log(9.0), abs=2e-3)
    assert m["overshoot_pct"] == 0.0 and m["step"] == -8.0


def test_never_settles_and_diverged_give_null():
    y = 10.0 + 1.0 * np.sin(T)                     # keeps swinging outside the band
    m = step_metrics(T, np.where(T < 1, 10 * T, y), 10.0)
    assert m["settling_time_s"] is None
    m = step_metrics(T, 10.0 * (1.0 - np.exp(-T)), 10.0, diverged=True)
    assert m["rise_time_s"] is None and m["overshoot_pct"] is None and m["settling_time_s"] is None
    m = step_metrics(T[:100], 0.1 * T[:100], 10.0)  # never reaches 90 %
    assert m["rise_time_s"] is None and m["settling_time_s"] is None


def test_chattering_figures():
    f = 7.0
    s = np.sin(2 * np.pi * f * T + 0.1)
    assert sign_flips_per_s(T, s) == pytest.approx(2 * f, rel=1e-3)
    assert sign_flips_per_s(T, np.ones_like(T)) == 0.0
    assert rms_rate(T, 3.0 * T) == pytest.approx(3.0)
    a = 0.5
    assert rms_rate(T, a * np.sin(2 * np.pi * f * T)) == pytest.approx(a * 2 * np.pi * f / math.sqrt(2), rel=1e-3)


def test_bang_bang_axis_closed_forms():
    b = bangbang.axis_bound(10.0, 5.0, 5.0)
    assert b["arrival_s"] == pytest.approx(2 * math.sqrt(10.0 / 5.0))
    assert b["peak_speed_m_s"] == pytest.approx(math.sqrt(10.0 * 5.0))
    # rise: from 1 m (accelerating) to 9 m (braking), symmetric profile
    t1 = math.sqrt(2 * 1.0 / 5.0)
    assert b["rise_time_s"] == pytest.approx(b["arrival_s"] - 2 * t1)
    assert b["settling_time_s"] < b["arrival_s"]


def test_bang_bang_settling_is_the_sampled_metric_of_the_extremal_trajectory():
    """The bound is the 2 %-settling time of the time-optimal path that comes to rest at the band's far
    edge; sample that path and measure it with step_metrics."""
    d, a1, a2 = 10.0, 9.9, 9.81
    b = bangbang.axis_bound(d, a1, a2)
    t = np.linspace(0, 4, 40001)
    y = np.array([bangbang._position(ti, d * 1.02, a1, a2) for ti in t])
    # measured against target d: the path ends exactly on the band edge, so use a hair wider band
    m = step_metrics(t, y, d, y0=0.0, band=0.02 + 1e-9)
    assert m["settling_time_s"] == pytest.approx(b["settling_time_s"], abs=1e-3)


def test_bounds_for_the_papers_step():
    af = load_airframe()
    b = bangbang.bounds(af, 35.0, (10.0, 10.0, 10.0))
    lim = b["limits"]
    assert lim["up_m_s2"] == pytest.approx(af.thrust_max_N / af.mass_kg - af.gravity_m_s2)
    assert lim["down_m_s2"] == af.gravity_m_s2
    assert lim["horizontal_m_s2"] == pytest.approx(af.gravity_m_s2 * math.tan(math.radians(35.0)))
    assert b["x"] == b["y"]
    assert b["x"]["arrival_s"] == pytest.approx(2 * math.sqrt(math.hypot(10, 10) / lim["horizontal_m_s2"]))
    # the paper's Z rise of 0.29 s is below even the time-optimal trajectory's (errata T1)
    assert b["z"]["rise_time_s"] > PAPER_TABLE_I["z"]["rise_time_s"]
    down = bangbang.bounds(af, 35.0, (0.0, 0.0, -10.0))["z"]
    assert down["accel_m_s2"] == af.gravity_m_s2


def test_format_table_shows_every_source_and_dash_for_null():
    ours = {"x": {"rise_time_s": 2.5, "overshoot_pct": 0.0, "settling_time_s": None},
            "y": {"rise_time_s": 2.5, "overshoot_pct": 0.0, "settling_time_s": 3.9}, "z": {}}
    txt = format_table({"paper": PAPER_TABLE_I, "ours": ours})
    lines = txt.splitlines()
    assert "paper" in lines[1] and "ours" in lines[1]
    x = next(line for line in lines if line.startswith("X"))
    assert "15.20" in x and "2.50" in x and x.split()[-1] == "-"
    z = next(line for line in lines if line.startswith("Z"))
    assert z.count("-") >= 3
    md = format_table_markdown({"paper": PAPER_TABLE_I, "ours": ours})
    assert md.splitlines()[2].startswith("| X | 1.00 | 2.50 |")
