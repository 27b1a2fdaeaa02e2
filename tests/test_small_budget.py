"""bench/small_budget.py's band entry (the time a signal enters the 2 % band for good) on closed forms, and its
command line (a first step that begins with "-")."""
from __future__ import annotations

import math

import numpy as np
import pytest

from benchload import load_bench

pytestmark = pytest.mark.unit


def _mod():
    return load_bench("small_budget")


def test_band_entry_of_a_first_order_approach_is_ln_50_time_constants():
    m = _mod()
    t = np.arange(0.0, 10.0, 1e-4)
    tau = 0.4
    r = 0.63 * (1.0 - np.exp(-t / tau))                 # 2 % of the step left at t = tau ln 50
    assert m.band_entry_s(t, r, 0.63) == pytest.approx(tau * math.log(50.0), abs=2e-4)
    # from a start that is not 0: the band is 2 % of the move, not of the target
    assert m.band_entry_s(t, 1.0 + r, 1.63, start=1.0) == pytest.approx(tau * math.log(50.0), abs=2e-4)


def test_band_entry_counts_the_last_exit_and_never_settling_is_nan():
    m = _mod()
    t = np.linspace(0.0, 4.0, 4001)
    r = np.where(t < 1.0, t, 1.0)
    r = np.where((t > 2.0) & (t < 2.5), 1.05, r)        # leaves the band again between 2 and 2.5 s
    assert m.band_entry_s(t, r, 1.0) == pytest.approx(2.5, abs=2e-3)
    assert math.isnan(m.band_entry_s(t, 0.5 * r, 1.0))     # ends outside the band


def test_first_step_with_a_minus_parses():
    m = _mod()
    a = m.parse_args(["--steps", "-0.63,0.00,-0.11@51;0.5,0,-1", "--autopilots", "px4"])
    assert a.steps == "-0.63,0.00,-0.11@51;0.5,0,-1" and a.autopilots == "px4"
