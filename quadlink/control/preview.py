"""The plan pre-rolled at a start: the reference's own delays, previewed [ours] (docs/control.md 11.11).

The vehicle does not follow the step shapers' plan (reference.StepShaper, PlanarShaper) but a delayed copy of it:

* the jerk filter (a moving average over T = jerk_filter_s) outputs the plan of T/2 ago (exactly, for the
  plan's linear parts: the mean of a ramp over [t - T, t] is its value at t - T/2);
* the x/y feedback compares the vehicle with the filtered plan of xy_feedback_delay_s D ago (the attitude command
  filter's lag, feedforward.py), so the vehicle's x and y follow the plan T/2 + D late.

Both delays are known and the plan is the controller's own, so what the vehicle would see late can be generated
early: at a (re)start the shaper is advanced P = preview_z_s (z) / preview_xy_s (x/y) before its first output, and the
x/y outputs of those P seconds go into the feedback's delay line (the feedback then compares with the plan from its
own start, while the feedforward acceleration is the plan's P - D ahead). With P = T/2 (z) and T/2 + D (x/y), the
filtered, delayed reference the vehicle follows is the raw plan itself (for its linear parts), so it arrives when
the plan does -- T/2 (z) and T/2 + D (x/y) sooner. What it costs: the plan's first P seconds are not flown as
planned but as the filters' step response (the feedforward acceleration starts at the plan's value P in, where the
jerk filter would have ramped it over T): the jerk bound of the first T/2 is given up, nothing else (the plan, its
limits and budgets are the same, evaluated with the first tick's budget for the P pre-rolled ticks).

The x/y pre-roll only where the vertical plan starts at or above 0.8 g of specific force (XY_MIN_G, the fade of
feedforward's lead): a descent starts at low collective, where the feedforward's tilt step costs roll/pitch torque the
attitude-priority mixer takes from the thrust (measured: (-5, 5, -3) @777 x overshoot max 5.2 % with it, 2.8 % gated).

Only at a start (SMCController.start: the offline runs, each Monte Carlo vehicle, every leg of `quadlink fly`):
a new target given to a running controller continues the plan already ahead. 0 = off (no pre-roll, bit for bit).
One value per batch (ValueError otherwise: the pre-roll is a number of shaper ticks for all vehicles).
"""
from __future__ import annotations


def ticks(value, dt: float, name: str) -> int:
    """The pre-roll in controller ticks: round(value / dt); value a float or a batch's (N,) array of one value."""
    if not isinstance(value, (int, float)):
        import numpy as np
        v = np.asarray(value, dtype=float)
        if v.size and not np.all(v == v.flat[0]):
            raise ValueError(f"{name}: a batch may not mix pre-rolls (got {float(v.min())} .. {float(v.max())} s)")
        value = float(v.flat[0]) if v.size else 0.0
    return int(round(value / dt))


def setup(ctl, g) -> None:
    """The shapers' pre-roll from preview_z_s / preview_xy_s (after the shapers exist; takes effect at reset()). A
    controller without one of the shapers (a stand-in that only uses feedforward's tilt lead) is left as it is."""
    for name, value in (("shape_z", g.preview_z_s), ("shape_xy", g.preview_xy_s)):
        shaper = getattr(ctl, name, None)
        if shaper is not None:
            shaper.preroll = ticks(value, ctl.dt, name.replace("shape", "preview") + "_s")
            shaper.preroll_smoothed = _smoothing(shaper) is not None
    if getattr(ctl, "shape_z", None) is not None and getattr(ctl, "shape_xy", None) is not None:
        ctl.shape_xy.preview_gate = (ctl.shape_z, ctl.c.gravity_m_s2, ctl.ops)


def _smoothing(shaper):
    """The shaper's jerk filter (StepShaper.smooth, PlanarShaper.smooth_x), None when off."""
    return getattr(shaper, "smooth", None) if hasattr(shaper, "smooth") else getattr(shaper, "smooth_x", None)


# the x/y pre-roll only where the vertical plan starts at or above this share of g of specific force (feedforward's
# LEAD_FADE_G[0]): a descent starts at low collective, where a tilt step costs torque the mixer takes from the thrust
XY_MIN_G = 0.8


def run(shaper, args) -> None:
    """The pending pre-roll of a shaper: its step(*args) that many ticks; the outputs kept in shaper.preroll_out. The
    x/y shaper's (args = tx, ty, a_lim, a_brake) only where the vertical plan's first acceleration (its own pre-roll
    done: StepShaper.a) leaves g + a >= XY_MIN_G g; elsewhere its pre-roll holds the start (a vehicle at rest: the
    same buffers as no pre-roll), i.e. per vehicle in a batch."""
    n, shaper.pending = shaper.pending, 0
    if shaper.preroll_smoothed and _smoothing(shaper) is None:
        shaper.preroll_out = None        # another roll-forward is stepping it with its smoothing off (the freeze
        return                           # guard's recovery, offboard/preroll.py): it does this job; no second one
    gate = shaper.preview_gate
    if gate is not None:
        shz, gz, ops = gate
        on = gz + shz.a >= XY_MIN_G * gz
        if getattr(on, "ndim", 0) == 0:
            if not bool(on):
                shaper.preroll_out = None
                return
        else:
            args = (ops.where(on, args[0], shaper.rx), ops.where(on, args[1], shaper.ry)) + tuple(args[2:])
    shaper.preroll_out = [shaper.step(*args) for _ in range(n)]


def feed_delay(ctl) -> None:
    """The x/y pre-roll's outputs into the feedback's delay lines (before this tick's), oldest first."""
    out, ctl.shape_xy.preroll_out = ctl.shape_xy.preroll_out, None
    dx, dy = ctl.delay_xy
    for o in out:
        dx.step(o[0], o[1])
        dy.step(o[3], o[4])
