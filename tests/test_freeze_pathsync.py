"""After a freeze the references go on along the leg's plan path (offboard/pathsync.py, issue 14): the geometry by
closed form, the path generated while the leg is flown (nothing at the resume), and a real-process lockstep flight.

At e731413 ArduPilot attitude (10, -10, -10), 0.6 s frozen at 0.05 x the offline settling (right after lift-off), ended
1.11 m off the path the unfrozen flight flies: z resumed at its plan's speed (3.5 m/s), x/y at 0.9 m/s where the plan
had 2 m/s, and the per-axis restart kept z's lead (0.26 m off at the resume)."""
from __future__ import annotations

import math
import types

import pytest

from quadlink.control.reference import PlanarShaper, StepShaper
from quadlink.offboard import pathsync
from quadlink.offboard.pathsync import K_SYNC_1_S, PLAN_TICKS_PER_TICK, PathSync, interp
from testkit import flightmatrix as fm

DT = 1.0 / 250.0


def _straight(start, target, n=101):
    """A plan path whose two axes move in proportion: fz = fh, a straight line start -> target."""
    sx, sy, sz = start
    tx, ty, tz = target
    H = math.hypot(tx - sx, ty - sy)
    return PathSync.of_points(start, target, [H * k / (n - 1) for k in range(n)],
                              [sz + (tz - sz) * k / (n - 1) for k in range(n)])


def test_interp_is_the_polyline_and_its_slope():
    xs, ys = [0.0, 1.0, 1.0, 3.0], [0.0, 2.0, 2.0, 3.0]
    assert interp(0.5, xs, ys) == pytest.approx((1.0, 2.0))
    assert interp(2.0, xs, ys) == pytest.approx((2.5, 0.5))         # over the flat stretch of xs to the next segment
    assert interp(-1.0, xs, ys) == pytest.approx((0.0, 2.0))        # clamped at the ends
    assert interp(9.0, xs, ys) == pytest.approx((3.0, 0.5))


def test_an_axis_ahead_of_a_straight_path_is_held_to_the_other_ones_pace():
    """On the straight path z = z0 + (Z / H) h: a reference d metres above it, x/y moving at v_h along the line, gets
    v_z <= (|Z| / H) v_h - K d; x/y ahead by d along the line, z at v_z: v_h <= (H / |Z|) v_z - K d."""
    start, target = (1.0, -2.0, 0.5), (7.0, 6.0, 5.5)                # H = 10 m, Z = 5 m
    sync = _straight(start, target)
    ux, uy = 0.6, 0.8
    h, d, vh = 4.0, 0.1, 3.0
    rx, ry = start[0] + h * ux, start[1] + h * uy
    cz, cxy = sync.caps(rx, ry, start[2] + 0.5 * h + d, vh * ux, vh * uy, 2.0, 0.3)
    assert cxy is None and cz == pytest.approx(0.5 * vh - K_SYNC_1_S * d)
    # x/y ahead: the reference at h + d along the line (and 0.2 m across it, which does not count), z at 0.5 h
    rx2, ry2 = start[0] + (h + d) * ux - 0.2 * uy, start[1] + (h + d) * uy + 0.2 * ux
    cz, cxy = sync.caps(rx2, ry2, start[2] + 0.5 * h, 0.0, 0.0, 1.5, 0.3)
    assert cz is None and cxy == pytest.approx(2.0 * 1.5 - K_SYNC_1_S * d)
    # on the path: no cap; far ahead: the floor
    assert sync.caps(rx, ry, start[2] + 0.5 * h, vh * ux, vh * uy, 1.5, 0.3) == (None, None)
    assert sync.caps(rx, ry, start[2] + 0.5 * h + 2.0, 0.0, 0.0, 1.5, 0.3) == (0.3, None)


def test_a_descent_leads_the_same_way():
    """Z < 0: the fraction of the leg, not the height, says who is ahead (z 0.1 m lower than the path is ahead)."""
    start, target = (0.0, 0.0, 10.0), (8.0, 0.0, 6.0)                 # H = 8, Z = -4
    sync = _straight(start, target)
    cz, cxy = sync.caps(4.0, 0.0, 10.0 - 2.0 - 0.1, 2.0, 0.0, -1.0, 0.3)
    assert cxy is None and cz == pytest.approx(0.5 * 2.0 - K_SYNC_1_S * 0.1)


def test_x_y_ahead_on_a_descent_is_held_to_the_descent_pace():
    """The pace of z is its speed *toward* the target: descending at 1 m/s on H = 8, Z = -4 lets x/y move 2 m/s."""
    sync = _straight((0.0, 0.0, 10.0), (8.0, 0.0, 6.0))
    cz, cxy = sync.caps(4.0 + 0.1, 0.0, 8.0, 0.0, 0.0, -1.0, 0.3)
    assert cz is None and cxy == pytest.approx(2.0 * 1.0 - K_SYNC_1_S * 0.1)


def test_short_moves_are_not_synchronised():
    assert not _straight((0.0, 0.0, 0.0), (0.3, 0.0, 5.0)).active
    assert not _straight((0.0, 0.0, 0.0), (5.0, 0.0, 0.2)).active
    assert _straight((0.0, 0.0, 0.0), (5.0, 0.0, 5.0)).active


def _grown(ctl, z_sh, xy_sh, start, limits, gov=None, n=1):
    p = PathSync.planned(ctl, z_sh, xy_sh, start, limits, gov)
    while not p.complete:
        p.grow(n)
    return p


def test_plan_path_from_rest_is_the_shapers_closed_form():
    """From rest both raw shapers accelerate at their limits: z = a_z t^2 / 2, h = a_xy t^2 / 2 (the discrete update
    is exact for a constant acceleration) until the speed limit or the braking curve; the plan ends at the target
    (fractions 1) and its generation in chunks of n ticks is the same path."""
    z_sh = StepShaper(2.0, 3.0, DT, smooth_s=0.3)
    xy_sh = PlanarShaper(4.0, 1.5, DT, smooth_s=0.3)
    ctl = types.SimpleNamespace(target=(6.0, 8.0, 5.0), c=types.SimpleNamespace(gravity_m_s2=9.81))
    lim = (3.0, 3.0, 2.0, 1.5, 4.0)
    p = _grown(ctl, z_sh, xy_sh, (0.0, 0.0, 0.0), lim)
    k = 50                                                           # 0.2 s: z at 0.6 m/s, x/y at 0.3 m/s
    t = k * DT
    assert p.fz[k] * 5.0 == pytest.approx(0.5 * 3.0 * t ** 2, rel=1e-9)
    assert p.fh[k] * 10.0 == pytest.approx(0.5 * 1.5 * t ** 2, rel=1e-9)
    assert p.fz[-1] == pytest.approx(1.0, abs=4e-4) and p.fh[-1] == pytest.approx(1.0, abs=2e-4)
    assert p.n_plan * DT < pathsync.PLAN_MAX_S and len(p.fh) == p.n_plan + 1
    assert z_sh.smooth is not None and z_sh.r == 0.0                  # the controller's own shapers are untouched
    q = _grown(ctl, z_sh, xy_sh, (0.0, 0.0, 0.0), lim, n=PLAN_TICKS_PER_TICK)
    assert q.fh == p.fh and q.fz == p.fz


def test_a_path_generated_so_far_caps_only_what_it_reaches():
    """Before the path is complete, a fraction beyond its end gets no cap (it would be judged against the end of
    what is generated, not the path); within it the cap is the complete path's."""
    z_sh = StepShaper(2.0, 3.0, DT, smooth_s=0.3)
    xy_sh = PlanarShaper(4.0, 1.5, DT, smooth_s=0.3)
    ctl = types.SimpleNamespace(target=(6.0, 8.0, 5.0), c=types.SimpleNamespace(gravity_m_s2=9.81))
    lim = (3.0, 3.0, 2.0, 1.5, 4.0)
    full = _grown(ctl, z_sh, xy_sh, (0.0, 0.0, 0.0), lim)
    part = PathSync.planned(ctl, z_sh, xy_sh, (0.0, 0.0, 0.0), lim)
    part.grow(100)                                                   # 0.4 s: h = 0.12 m, z = 0.24 m
    assert not part.complete and len(part.fh) == 101
    h, z = 0.5 * 10.0 * part.fh[-1], 0.5 * 5.0 * part.fz[-1]          # half-way along the generated part
    args = (0.6 * h, 0.8 * h, z + 0.1, 0.3 * 0.6, 0.3 * 0.8, 1.0, 0.3)  # z 0.1 m above the path: ahead
    assert part.caps(*args) == full.caps(*args) and part.caps(*args)[0] is not None
    beyond = (0.6 * 3.0, 0.8 * 3.0, 1.0, 0.6, 0.8, 1.0, 0.3)         # x/y 3 m along, z 1 m: beyond both fractions
    assert part.caps(*beyond) == (None, None) and full.caps(*beyond) != (None, None)


def _fly_offline(planner, n=500):
    """ArduPilot-like attitude SMC on robust_inner stepped from rest toward (10, 10, 10) with the freeze governor
    (its state: the vehicle held at the start); returns the shapers' (z, x, y) and limits per tick, the governor
    and the controller."""
    from quadlink.control.controller import SMCController
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.offboard.freeze import FreezeGovernor
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="attitude")
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.295, tilt_max_rad=math.radians(35.0))
    gov.planner = planner
    st = [0.0] * 12
    ctl.start(st, (10.0, 10.0, 10.0), 0.0)
    out = []
    for _ in range(n):
        gov.apply(ctl)
        ctl.update_position(st)
        out.append((ctl.shape_z.r, ctl.shape_xy.rx, ctl.shape_xy.ry, ctl.shape_z.a_max, ctl.shape_xy.v_max))
    return out, gov, ctl


def test_the_plan_generated_during_the_leg_leaves_the_flight_unchanged():
    """The governor generates the leg's plan path as it flies (PLAN_TICKS_PER_TICK a tick, on copies): the
    references and limits of every tick are those without it, bit for bit, and the path is complete long before the
    leg is (a 10 m leg's 5.27 s plan at 3 plan ticks a tick: within 2 s)."""
    with_plan, gov, ctl = _fly_offline(True)
    without, gov0, _ = _fly_offline(False)
    assert with_plan == without
    assert gov0.sync is None and gov.sync is not None and gov.sync.complete and not gov.sync_on
    assert gov.sync.n_plan <= 500 * PLAN_TICKS_PER_TICK and gov.sync.fz[-1] == pytest.approx(1.0, abs=2e-3)
    # the plan is the governed one: the hold limit slows its approach (5.27 s against 5.00 s at the nominal limits
    # alone), and the governor it copies is untouched
    free = _grown(ctl, gov.sync._qz, gov.sync._qxy, (0.0, 0.0, 0.0), (gov.z0[0], gov.z0[1], gov.vz0, gov.xy0, gov.vxy0))
    assert gov.sync.n_plan > free.n_plan + 50
    assert gov.planner and gov.n_sync_ticks == 0


def test_freeze_right_after_lift_off_on_the_attitude_output_ends_on_the_path(tmp_path):
    """ArduPilot attitude (10, -10, -10), 0.6 s frozen at 0.05 x the offline settling in vehicle time (lockstep, real
    UDP): within 1 m of the path the same case flies without the freeze (e731413: 1.11 m)."""
    o = fm.judge(fm.run_case(fm.Case("ardupilot", "attitude", "10,-10,-10", "vfreeze:0.6@0.05",
                                     fly_args=("--no-plots",)), tmp_path / "flight"))
    assert o.ok, f"{o.case.name}: {o.failures}\n{o.log_tail}"
    link = o.metrics["link"]
    assert link["stalls"] == 1 and link["freeze_sync_ticks"] > 0
