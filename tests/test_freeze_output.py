"""The freeze guard reads the controller's output (quadlink/offboard/freeze.py): its x/y bounds differ per output
(attitude: the hold limit through the planar shaper's v_max and the two-stage stop; rates: the limit in a_max and
the held-rate bounds), so a controller that does not say what it sends is refused at once with a clear error
instead of being flown as the attitude output (the old getattr(ctl, "output", "attitude") default)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor

AF = load_airframe()
KW = dict(hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0))


def _ctl(output):
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output=output)
    ctl.start([0.0] * 12, (0.52, 0.0, 0.78), 0.0)       # a small climb with a horizontal move
    ctl.shape_xy.rx, ctl.shape_xy.vx = 0.22, 0.52
    ctl.shape_z.r, ctl.shape_z.v = 0.37, 0.94
    return ctl


def test_a_controller_without_an_output_is_refused_with_a_clear_error():
    with pytest.raises(TypeError, match="needs a controller with an output"):
        FreezeGovernor(SimpleNamespace(), **KW)
    ctl = _ctl("attitude")
    del ctl.output                                      # a controller that lost it is not flown as 'attitude'
    with pytest.raises(TypeError, match="SMCController without one"):
        FreezeGovernor(ctl, **KW)


def test_each_output_gets_its_own_bounds():
    """The same state: the attitude output keeps a_max nominal and limits the speed; the rates output limits a_max
    (its braking too) and counts on the constant worst-case stop."""
    att, rat = _ctl("attitude"), _ctl("rates")
    ga, gr = FreezeGovernor(att, **KW), FreezeGovernor(rat, **KW)
    ga.apply(att)
    gr.apply(rat)
    assert att.shape_xy.a_max == ga.xy0 and att.shape_xy.v_max < ga.vxy0
    assert rat.shape_xy.a_max < gr.xy0
    assert ga.xy_braking(att).t1 > 0.0                  # two stages: the low room only until z is at rest
    assert gr.xy_braking(rat).t1 == 0.0                 # one constant deceleration
