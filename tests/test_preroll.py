"""The freeze guard's recovery (quadlink/offboard/preroll.py) fills the delay lines of the lagged references
(offboard/inner.py LaggedReference, read through its stages() accessor) so that the reference the feedback sees
after a stall starts at the vehicle, with its velocity, on the new plan -- not at the restart point held for the
inner-loop lag (docs/history/flying-real-vehicles-sessions.md 11.2)."""
from __future__ import annotations

import math

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor
from quadlink.offboard.inner import LaggedReference, adapt_outer_loop, response_from_params

AF = load_airframe()


def _flight_ctl():
    g = load_gains("robust_inner")
    ctl = SMCController(AF, g, 250.0, output="rates")
    adapt_outer_loop(ctl, g, response_from_params("px4", {}, AF), "rates")
    return ctl


def test_stages_exposes_the_wrapped_shaper_and_its_delay_lines():
    ctl = _flight_ctl()
    for sh, axes in ((ctl.shape_xy, 2), (ctl.shape_z, 1)):
        assert isinstance(sh, LaggedReference)
        raw, delays, dacc = sh.stages()
        assert not isinstance(raw, LaggedReference) and len(delays) == axes and delays[0].n > 0
        assert (dacc is None) == (axes == 2)


def test_recovery_starts_the_lagged_reference_at_the_moving_vehicle():
    ctl = _flight_ctl()
    st = [0.0] * 12
    st[6], st[7] = 2.0, 1.5                  # 2 m up, climbing at 1.5 m/s (paper frame, z up)
    st[8], st[9] = 1.0, 2.0                  # x 1 m, 2 m/s toward the target
    ctl.start(st, (6.0, 0.0, 5.0), 0.0)
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.34, tilt_max_rad=math.radians(35.0))
    gov.recover(ctl, st)
    _, delays, _ = ctl.shape_xy.stages()
    assert len(delays[0].buf) == delays[0].n
    rx, vx, _, ry, vy, _ = ctl.shape_xy.step(6.0, 0.0)
    # the delayed x reference comes out at the vehicle (within a tick of its motion) with its speed ...
    assert abs(rx - st[8]) < 0.02 and abs(vx - st[9]) < 0.1 and abs(ry) < 1e-9, (rx, vx, ry)
    rz, vz, _ = ctl.shape_z.step(5.0)
    assert abs(rz - st[6]) < 0.02 and abs(vz - st[7]) < 0.2, (rz, vz)
    # ... and both move on with it through the whole delay (a reset alone holds the restart point that long)
    n = delays[0].n
    for _ in range(n - 1):
        rx, vx, _, _, _, _ = ctl.shape_xy.step(6.0, 0.0)
        rz, vz, _ = ctl.shape_z.step(5.0)
    assert rx - st[8] > 0.8 * st[9] * n * ctl.dt, (rx, n)
    assert rz - st[6] > 0.8 * st[7] * n * ctl.dt, (rz, n)
