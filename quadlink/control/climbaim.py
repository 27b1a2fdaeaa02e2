"""A lagging climb's aim above its target [ours] (docs/control.md 11.19; [reference] climb_lag_aim_fraction f, 0 = off).

A vehicle latched by climb_lag_brake (budget.climb_lag_brake: it lags its climb from the start -- a weak vehicle at full
collective behind its plan) reaches its height from below at the end of the plan's braking, 0.1-0.3 m behind the plan and
still climbing at ~1.4 m/s, and brakes the last part near rotors-off; the z settling counts from its passing 0.98 D (the
2 % band, D the step). The time-optimal stop the settling limit is made of (the bang-bang bound) passes 0.98 D on its way
to 1.02 D, while these vehicles stop at D: their z overshoot is nil (p95 0.00 % on issue 10's population). With f > 0 the
vertical plan of a latched climb aims at

    tz + f h,   h = max(tz - z, 0) when the move began (a climb's height to go [m]; a descent: h = 0),

from the tick the latch sets until the plan is within a tenth of that aim (r >= tz + RELEASE f h); from then on the aim
returns to tz linearly over RETURN_S, tz + f h max(1 - t / RETURN_S, 0), t the time since (a step back to tz at once
put the plan's descent on the vehicle's arrival: seed 31337 run 85, T/W 1.27, then sagged into a limit cycle at its
thrust ceiling and did not converge; over 0.5 s it converges). The plan's braking, the x/y plans that wait on it (the
tilt room of z's braking, z's stop time) and the latch are as before; they see the aimed height. An unlatched vehicle,
a descent, f = 0: tz, bit for bit. Floats or (N,) arrays with per-vehicle gains (a vehicle with f = 0 gets tz).
"""
from __future__ import annotations

from quadlink.core.ops import SCALAR

RELEASE = 0.9        # the aim is given up once the plan is this share of the way to it above the target ...
RETURN_S = 0.5       # ... linearly over this time [s] (a step back of f h: at f h / RETURN_S m/s)


def setup(ctl, g) -> None:
    """ctl.climb_aim: f (None: off -- no latch to act on, or f = 0, or no observer); after budget.setup's climb_lag."""
    f = g.climb_lag_aim_fraction
    off = (isinstance(f, float) and f == 0.0) or getattr(ctl, "climb_lag", None) is None
    ctl.climb_aim = None if off else f
    ctl.climb_aim_move = None                     # the move (target) the aim was set for
    ctl.climb_aim_h = 0.0                         # f h of that move [m]
    ctl.climb_aim_done = False                    # released (per vehicle in a batch)
    ctl.climb_aim_t = 0.0                         # time since the release [s]


def target_z(ctl, tz, z):
    """The vertical plan's target [m] this tick: tz + f h while the move's latched climb has not yet been released,
    then returning to tz over RETURN_S (module docstring); tz otherwise. z: the vehicle's height [m] (read when a new
    move starts)."""
    f = ctl.climb_aim
    if f is None:
        return tz
    ops, shz = ctl.ops, ctl.shape_z
    if ctl.climb_aim_move is not ctl.target:      # a new move: its height to climb, nothing released yet
        ctl.climb_aim_move = ctl.target
        ctl.climb_aim_h = f * ops.maximum(tz - z, 0.0)
        ctl.climb_aim_done = False if ops is SCALAR else z * 0.0 > 1.0
        ctl.climb_aim_t = 0.0 * z                 # time since the release [s]
    h = ctl.climb_aim_h
    reached = (shz.r >= tz + RELEASE * h) & (h > 0.0)
    if ops is SCALAR:
        if ctl.climb_aim_done or reached:
            ctl.climb_aim_done = True
            ctl.climb_aim_t += ctl.dt
        w = max(1.0 - ctl.climb_aim_t / RETURN_S, 0.0) if ctl.climb_aim_done else 1.0
        return tz + h * w if ctl.climb_lag_on else tz
    ctl.climb_aim_done = ctl.climb_aim_done | reached
    ctl.climb_aim_t = ctl.climb_aim_t + ops.where(ctl.climb_aim_done, ctl.dt, 0.0)
    w = ops.where(ctl.climb_aim_done, ops.maximum(1.0 - ctl.climb_aim_t / RETURN_S, 0.0), 1.0)
    return tz + ops.where(ctl.climb_lag_on, h * w, 0.0)
