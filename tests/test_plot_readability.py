"""Plots a person would rather look at (issue 13 item 4): the controls' moving average removes a sign-switching
law's chattering but keeps the signal; the path figure and the tracking-error panel are written; internals.csv
has a unit on every column."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.unit


def test_moving_average_cancels_chatter_and_keeps_a_ramp():
    from quadlink.analysis.plots import moving_average
    t = np.arange(0.0, 2.0, 0.004)                                   # 250 Hz
    chatter = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)       # +-1 every tick: a solid band when plotted
    slow = np.sin(2 * np.pi * 0.5 * t)
    m = moving_average(t, slow + chatter, 0.1)
    inner = slice(20, -20)
    assert np.abs(m[inner] - slow[inner]).max() < 0.06              # the band is gone, the 0.5 Hz signal stays
    ramp = moving_average(t, t, 0.1)
    assert np.allclose(ramp[inner], t[inner], atol=0.0025)          # a straight line is unchanged (half a tick)


def test_path_figure_and_tracking_error_panel_are_written(tmp_path):
    from quadlink.analysis import plots
    t = np.linspace(0, 8, 400)
    ref = np.column_stack([2 * np.cos(t) - 2, -2 * np.sin(t), np.full_like(t, -2.0)])
    pos = ref + 0.01
    assert plots.plot_path(tmp_path / "path.png", t, pos, ref).stat().st_size > 10_000
    assert plots.plot_positions(tmp_path / "pos.png", t, pos, reference=ref).stat().st_size > 10_000
    with pytest.raises(ValueError, match="pos_ned"):
        plots.plot_path(tmp_path / "bad.png", t, pos[:, :2], ref)


def test_internals_csv_header_has_a_unit_on_every_column():
    from quadlink.offboard.loop import LOG_COLUMNS
    from quadlink.offboard.report import UNITS, csv_header
    assert set(UNITS) == set(LOG_COLUMNS)
    cols = csv_header().split(",")
    assert len(cols) == len(LOG_COLUMNS) and all(c.endswith("]") and "[" in c for c in cols)
    assert cols[0] == "t[s]" and "U2[N m]" in cols and "latency[us]" in cols and "x[m]" in cols
