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
    (its braking too). Both count on the same two-stage stop (the low tilt room only until z is at rest, the hover
    room after it): the rates output's constant worst case (xy_brake while z moves at all) held a near-level 3.2 m
    move's cruise to 1.6 m/s until session 18."""
    att, rat = _ctl("attitude"), _ctl("rates")
    ga, gr = FreezeGovernor(att, **KW), FreezeGovernor(rat, **KW)
    ga.apply(att)
    gr.apply(rat)
    assert att.shape_xy.a_max == ga.xy0 and att.shape_xy.v_max < ga.vxy0
    assert rat.shape_xy.a_max < gr.xy0
    ba, br = ga.xy_braking(att), gr.xy_braking(rat)
    assert ba.t1 > 0.0 and ba.a2 > ba.a1                # two stages: the low room only until z is at rest
    assert (br.a1, br.t1, br.a2) == pytest.approx((ba.a1, ba.t1, ba.a2))   # the rates output's stop: the same
    assert br.a2 > gr.xy_brake(rat)                     # after z is at rest more than the constant worst case
