"""The plan pre-rolled at a start (Gains.preview_z_s / preview_xy_s, quadlink/control/preview.py); 0 = off.

Closed form. A moving average over T of a plan outputs, on the plan's linear parts, the plan of T/2 ago; a delay line
of D outputs the filtered plan of D ago. So a shaped step's filtered reference enters its 2 % band T/2 after the raw
plan does, and the x/y feedback's reference T/2 + D after; pre-rolled by T/2 (z) and T/2 + D (x/y) at the start,
both enter it with the raw plan (to a tick). Closed loop: the nominal [10, 10, 10] with the robust gains settles in
z T/2 sooner with preview_z_s = T/2 (the vehicle follows its filtered vertical reference to a tick); x T/2 + D sooner
(at least) with preview_xy_s = T/2 + D where the z lag priority leaves the x/y budget alone (z_lag_priority_1_s 0). A new target
given to a running controller does not pre-roll again; a descent's x/y plan is not pre-rolled (it starts below 0.8 g);
batch == scalar (also climb and descent in one batch); a batch of mixed pre-rolls is refused.
Removing the pre-roll, the delay-line feed, or feeding it newest-first fails a test.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.analysis import bangbang
from quadlink.analysis.metrics import step_metrics
from quadlink.control import feedforward, preview
from quadlink.control.controller import SMCController
from quadlink.control.reference import DelayLine, PlanarShaper, StepShaper
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch
from quadlink.sim.closedloop import simulate

DT = 1.0 / 250.0
T = 32 * DT                      # jerk filter window: T/2 = 16 ticks exactly
D = 34 * DT                      # x/y feedback delay
AF = load_airframe()
ROBUST = load_gains("robust")
OFF = ROBUST.replace(preview_z_s=0.0, preview_xy_s=0.0)   # robust.toml has the pre-roll on since S10: measure from off


def band_entry(sig, target, band=0.02):
    """Tick index from which |sig - target| <= band |target| to the end."""
    out = np.nonzero(np.abs(np.asarray(sig) - target) > band * abs(target))[0]
    return int(out[-1]) + 1 if out.size else 0


def _z(smooth_s, preroll=0, n=1500):
    s = StepShaper(14.0, 9.0, DT, smooth_s=smooth_s, a_max_neg=4.7)
    s.preroll = preroll
    s.reset(0.0)
    return [s.step(10.0)[0] for _ in range(n)]


def test_vertical_plan_prerolled_by_half_the_window_arrives_with_the_raw_plan():
    raw = band_entry(_z(0.0), 10.0)
    filt = band_entry(_z(T), 10.0)
    pre = band_entry(_z(T, preroll=16), 10.0)
    assert abs(filt - raw - 16) <= 1, (raw, filt)          # the jerk filter's T/2
    assert abs(pre - raw) <= 1, (raw, pre)


def _xy(smooth_s, preroll=0, delay_ticks=34, n=1500):
    """The x/y feedback's reference (feedforward.delayed_xy) of a PlanarShaper to (10, 10), and the feedforward."""
    sxy = PlanarShaper(10.0, 5.7, DT, smooth_s=smooth_s)
    sxy.preroll = preroll
    ctl = SimpleNamespace(shape_xy=sxy, att_lead=None, delay_xy=(DelayLine(delay_ticks), DelayLine(delay_ticks)))
    sxy.reset(0.0, 0.0)
    for d in ctl.delay_xy:
        d.reset(0.0, 0.0)
    xs, ax = [], []
    for _ in range(n):
        rx, vx, a, ry, vy, _ay = sxy.step(10.0, 10.0)
        (x, _), _ = feedforward.delayed_xy(ctl, rx, vx, ry, vy, 0.0)
        xs.append(x)
        ax.append(a)
    return xs, ax


def test_horizontal_plan_prerolled_by_half_window_plus_delay_arrives_with_the_raw_plan():
    raw = band_entry(_xy(0.0, delay_ticks=0)[0], 10.0)
    late = band_entry(_xy(T)[0], 10.0)
    xs, ax = _xy(T, preroll=16 + 34)
    assert abs(late - raw - 50) <= 1, (raw, late)          # T/2 + D
    assert abs(band_entry(xs, 10.0) - raw) <= 1, (raw, band_entry(xs, 10.0))
    # the feedback starts at the plan's start (its 16th tick: K - D) and moves on from there, oldest output first
    assert 0.0 < xs[0] < 0.01 and np.all(np.diff(xs) >= -1e-12) and np.max(np.diff(xs)) < 10.0 * DT
    # the feedforward of the first tick is the filtered plan's acceleration 50 ticks in: the full (per-axis) limit
    assert ax[0] == pytest.approx(5.7 / np.sqrt(2.0), rel=1e-6)


def _settle(res, ax, d):
    return step_metrics(res.col("t"), res.col(ax), d)["settling_time_s"]


def test_nominal_step_settles_half_a_window_sooner_in_z():
    T2 = round(ROBUST.jerk_filter_s / DT / 2) * DT
    off = simulate(AF, OFF, (10.0, 10.0, 10.0), 6.0)
    on = simulate(AF, OFF.replace(preview_z_s=T2), (10.0, 10.0, 10.0), 6.0)
    gain = _settle(off, "z", 10.0) - _settle(on, "z", 10.0)
    assert gain == pytest.approx(T2, abs=2 * DT), gain
    # issue 10's nominal criterion on z (settling <= 1.3 x the bang-bang bound): met with it, not without
    bound = bangbang.bounds(AF, ROBUST.tilt_max_deg, (10.0, 10.0, 10.0))["z"]["settling_time_s"]
    default = simulate(AF, ROBUST, (10.0, 10.0, 10.0), 6.0)
    assert _settle(default, "z", 10.0) <= 1.3 * bound < _settle(off, "z", 10.0)


def test_nominal_step_settles_half_a_window_plus_delay_sooner_in_x_without_the_lag_priority():
    T2 = round(ROBUST.jerk_filter_s / DT / 2) * DT
    nd = round(ROBUST.xy_feedback_delay_s / DT) * DT
    g = OFF.replace(z_lag_priority_1_s=0.0, preview_z_s=T2)
    off = simulate(AF, g, (10.0, 10.0, 10.0), 6.0)
    on = simulate(AF, g.replace(preview_xy_s=T2 + nd), (10.0, 10.0, 10.0), 6.0)
    gain = _settle(off, "x", 10.0) - _settle(on, "x", 10.0)
    # at least the preview; a little more, as the x/y plan, ahead of the vertical one, leaves z's braking sooner
    assert T2 + nd - 2 * DT < gain < T2 + nd + 0.08, gain


def test_a_new_target_on_a_running_controller_does_not_preroll():
    ctl = SMCController(AF, ROBUST.replace(preview_z_s=0.064, preview_xy_s=0.2))
    state = [0.0] * 12
    ctl.start(state, (0.0, 0.0, 0.0))
    for _ in range(10):
        ctl.update_position(state)
    z0 = ctl.shape_z.r
    ctl.set_target(10.0, 10.0, 10.0)
    ctl.update_position(state)
    assert abs(ctl.shape_z.r - z0) < 1e-3                  # one tick of the plan, not 16
    ctl.start(state, (0.0, 0.0, 10.0))                      # a restart pre-rolls
    assert ctl.shape_z.pending == 16 and ctl.shape_xy.pending == 50


def test_batch_equals_scalar_with_preview():
    heavy = AF.__class__(**{**AF.__dict__, "mass_kg": AF.mass_kg * 1.2})
    g = ROBUST.replace(preview_z_s=0.064, preview_xy_s=0.2)
    assert_batch_equals_scalar([AF, heavy], [g, g], (3.0, -2.0, 4.0), 3.0)


def test_a_batch_of_mixed_prerolls_is_refused():
    gs = [ROBUST.replace(preview_z_s=0.064), ROBUST.replace(preview_z_s=0.0)]
    with pytest.raises(ValueError, match="preview_z_s: a batch may not mix"):
        simulate_batch(Stacked.broadcast(AF, 2), Stacked.of(gs), (1.0, 1.0, 1.0), 0.1)
    assert preview.ticks(np.array([0.2, 0.2]), DT, "preview_xy_s") == 50


@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_bad_preview_is_a_clear_error(bad):
    with pytest.raises(ValueError, match="preview_xy_s"):
        ROBUST.replace(preview_xy_s=bad)


def _first_xy_accel(gains, target):
    ctl = SMCController(AF, gains)
    state = [0.0] * 12
    ctl.start(state, target)
    ctl.update_position(state)
    return ctl.position_ref[2], ctl.shape_xy.rx


def test_xy_preroll_only_where_the_vertical_plan_starts_at_or_above_0p8_g():
    """A descent starts at low collective (g - 4.7 m/s^2 < 0.8 g): its x/y plan is not pre-rolled (the first tick is the
    plain one), a climb's and a level move's are (the feedforward starts 16 ticks into the plan)."""
    g = ROBUST.replace(preview_z_s=0.064, preview_xy_s=0.064)
    for target, rolled in (((3.0, -2.0, -4.0), False), ((3.0, -2.0, 4.0), True), ((3.0, -2.0, 0.0), True)):
        on, off = _first_xy_accel(g, target), _first_xy_accel(g.replace(preview_xy_s=0.0), target)
        assert (on != off) is rolled, (target, on, off)
        if rolled:
            assert on[1] > off[1] > 0.0


def test_batch_equals_scalar_with_the_xy_gate_per_vehicle():
    """Climb and descent in one batch: the descent's x/y plan holds its start during the pre-roll (the same buffers as
    no pre-roll for a vehicle at rest), the climb's advances -- each as its scalar flight."""
    g = ROBUST.replace(preview_z_s=0.064, preview_xy_s=0.064)
    tg = np.array([[3.0, -2.0, 4.0], [3.0, -2.0, -4.0]])
    res = simulate_batch(Stacked.broadcast(AF, 2), Stacked.of([g, g]), (tg[:, 0], tg[:, 1], tg[:, 2]), 3.0, record=True)
    for i in range(2):
        ref = simulate(AF, g, tuple(tg[i]), 3.0).log
        scale = np.maximum(np.abs(ref).max(axis=0), 1.0)
        assert (np.abs(res.log[:, :, i] - ref) / scale).max() < 1e-6, i


def test_no_second_roll_forward_inside_the_freeze_guards_recovery():
    """offboard/preroll.py rolls a restarted controller's raw shapers forward with their smoothing off (the freeze
    guard's recovery): that roll is the pre-roll's job already, so a pending pre-roll is dropped, not run inside it."""
    ctl = SMCController(AF, ROBUST.replace(preview_z_s=0.064, preview_xy_s=0.064))
    ctl.start([0.0] * 12, (3.0, -2.0, 4.0))
    raw, saved = ctl.shape_z, ctl.shape_z.smooth
    raw.smooth = None
    raw.step(4.0)                                            # one raw tick, as the recovery's loop does
    raw.smooth = saved
    assert raw.pending == 0 and raw.v == pytest.approx(raw.a * DT, rel=1e-9)   # one tick of the plan, not 17
    sxy, sx = ctl.shape_xy, ctl.shape_xy.smooth_x
    sxy.smooth_x = sxy.smooth_y = None
    sxy.step(3.0, -2.0)
    sxy.smooth_x, sxy.smooth_y = sx, sx
    assert sxy.pending == 0 and sxy.preroll_out is None
