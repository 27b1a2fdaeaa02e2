"""The shaped heading after a restart of the controller (quadlink/offboard/yaw.restart_heading, called by
offboard/loop.restart at a step or leg start and on the resume after a stall): it restarts at the measured heading
*and yaw rate*. Before, the controller's start() reset it at rest: a vehicle turning at 0.8 rad/s when quadlink froze
was sent a heading whose rate dropped to 0 at once (the autopilot brakes the turn at its own limits) and then the
turn was started again."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard import yaw
from quadlink.offboard.loop import restart

AF = load_airframe()
RATE, ACC = math.radians(120.0), math.radians(108.0)


def _ctl():
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="attitude")
    ctl.filt_psi = yaw.YawShaper(RATE, ACC, ctl.dt)
    return ctl


def _turning(psi, r):
    st = [0.0] * 12
    st[6], st[4], st[5] = 2.0, psi, r                 # hovering 2 m up, heading psi, turning at r
    return st


def test_restart_mid_turn_keeps_turning_at_the_measured_rate():
    ctl = _ctl()
    st = _turning(0.3, 0.8)
    restart(ctl, st, (1.0, 0.0, 2.0), math.radians(90.0))
    assert ctl.filt_psi.r == pytest.approx(0.3) and ctl.filt_psi.v == pytest.approx(0.8)
    # the heading sent next moves on at that rate: no rate step at the restart (|r''| <= the shaper's limit)
    rates = [ctl.filt_psi.step(math.radians(90.0))[1] for _ in range(3)]
    assert abs(rates[0] - 0.8) <= ACC * ctl.dt + 1e-9
    assert all(abs(b - a) <= ACC * ctl.dt + 1e-9 for a, b in zip(rates, rates[1:]))


def test_a_measured_rate_beyond_the_shapers_limit_is_capped():
    ctl = _ctl()
    restart(ctl, _turning(0.0, -5.0), (0.0, 0.0, 2.0), 0.0)
    assert ctl.filt_psi.v == pytest.approx(-RATE)


def test_the_paper_filter_is_left_as_the_controller_resets_it():
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="attitude")
    restart(ctl, _turning(0.3, 0.8), (0.0, 0.0, 2.0), 0.3)
    assert not isinstance(ctl.filt_psi, yaw.YawShaper) and ctl.filt_psi.v == 0.0
