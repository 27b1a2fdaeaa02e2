"""The wind's push along the x/y braking, learned in flight without a known drag [ours] (docs/control.md 11.17).

Under linear drag the horizontal disturbance per unit mass is d = -k (v - w) = p - k v: p = k w is what the wind does
to a vehicle at rest -- where every braking ends -- and -k v the drag of the vehicle's own motion, which helps a
braking against the motion while it is fast and is gone at the stop. The controller's model has no drag (the paper's;
the sim's is 0.15 N s/m with wind), so k is unknown. The disturbance estimate d_hat (observer.ESO, double pole omega =
observer_xy_rad_s) sees p - k v through its own low-pass H (d_hat = H d, from d_hat = 0 at the flight's start), so the
regression is made on the same filter's outputs: h = H 1 (its step response) and H v (per axis), from two shadow ESOs
that observe the integrals of 1 and of v with no applied acceleration. Least squares over the flight, exponentially
weighted with window T = wind_push_window_s, one slope for x and y:

    min_{p_x, p_y, k}  sum w [ (d_x - p_x h + k H v_x)^2 + (d_y - p_y h + k H v_y)^2 ]
    k_hat = clip( ((S_hdx S_hvx + S_hdy S_hvy) / S_hh - S_vd) / (S_vv - (S_hvx^2 + S_hvy^2) / S_hh + V0 n), 0, K_MAX )

(S_ab = the weighted sum of a b, S_vv and S_vd summed over both axes, n the weighted count; V0 a prior variance, so
without motion k_hat -> 0). The push at rest is then p_hat = d_hat + k_hat v (the gust of the moment included), and the
x/y braking curve may count only on

    a_brake' = max(a_brake - max(p_hat . u, 0), min(a_brake, 0.1)),   u = the unit vector from the x/y plan to its target

a tailwind's push is taken from the deceleration the plan brakes with; a headwind gives nothing back (the safe side: the
plan keeps its no-overshoot curve); no wind and no drag give d_hat = 0, p_hat = 0, a_brake unchanged. The push narrows
that curve only: the z lag priority, which floors the x/y plan's acceleration budget at a_brake while the vehicle lags
its climb (budget.observer_budget), keeps the room before the push (>= a_brake', so the plan can still brake on its
curve). Taking the push there too (session 14) set the x/y plan's acceleration in a lagging climb by the push of the
moment, gusts and all: row C @808531 run 941 (0.90 kg, T/W 1.21, wind (4.65, 1.85) m/s) flew x 6.0 % past, not
converged (off 0.54 %; 0.18 % with the floor kept; docs/control.md 11.18). Why the slope
matters (docs/control.md 11.16): with d_hat itself (p_hat = d_hat) the plan counts on the drag of its own speed, which
is gone at the end of the braking, and overshoots by as much; with the sim's drag told (k known) the heavy vehicles in
wind (--vary mass=0.4,... --wind 5,2) overshoot less, but a drag the controller assumes where there is none (the calm
nominal step) costs time. Floats or (N,) arrays (one flight's vehicles); 0 = off, bit for bit.
"""
from __future__ import annotations

from quadlink.control.observer import ESO

V0_M2_S2 = 0.5          # prior variance of the vehicle's speed [m^2/s^2]: below this much motion the slope goes to 0
K_MAX_1_S = 1.0         # the slope's bound [1/s] (drag / mass; the sim's 0.15 N s/m on 0.4-0.9 kg: 0.17-0.38)
FLOOR_M_S2 = 0.1        # the braking deceleration the push never takes the plan below [m/s^2] (the budget's floor)
DIST_EPS_M = 1e-3       # the x/y plan this close to its target has no braking direction [m]


def setup(ctl, g) -> None:
    """wind_push_window_s T > 0 (observer laws): the regression is on; 0 = off (ctl.wind_push None)."""
    t = g.wind_push_window_s
    ctl.wind_push = None if (isinstance(t, float) and t == 0.0) or not ctl.observe else t
    ctl.wind_k = None                         # k_hat of the last tick [1/s] (None: off or not started)
    if ctl.wind_push is not None:
        ctl.wind_shadow = tuple(ESO(g.observer_xy_rad_s, ctl.dt, float("inf"), ctl.ops) for _ in range(3))
    reset(ctl)


def reset(ctl) -> None:
    """A new flight (controller.start): the regression starts afresh with the disturbance estimate (d_hat = 0)."""
    ctl.wind_sums = ctl.wind_int = None


def update(ctl, dxh, dyh, vx, vy):
    """One tick: d_hat (dxh, dyh) [m/s^2] against the vehicle's velocity (vx, vy) [m/s]; returns the push at rest
    (p_x, p_y) [m/s^2], or None when off."""
    t = ctl.wind_push
    if t is None:
        return None
    ops, dt, sh = ctl.ops, ctl.dt, ctl.wind_shadow
    if ctl.wind_int is None:                  # the flight's first tick: the shadows start where d_hat does
        z = 0.0 * vx
        ctl.wind_int = (z, z, z)              # the integrals of 1, v_x, v_y [s], [m]
        for e in sh:
            e.reset(z)
        ctl.wind_sums = (z,) * 8
    i1, ix, iy = ctl.wind_int
    h, fx, fy = sh[0].correct(i1), sh[1].correct(ix), sh[2].correct(iy)     # H 1, H v_x, H v_y
    for e in sh:
        e.predict(0.0)
    ctl.wind_int = (i1 + dt, ix + dt * vx, iy + dt * vy)
    if isinstance(t, float):
        w = dt / t if dt < t else 1.0
    else:                                     # a batch's per-vehicle windows (0: that vehicle is off)
        w = ops.minimum(dt / ops.maximum(t, 1e-12), 1.0)
    new = (1.0, h * h, h * dxh, h * dyh, h * fx, h * fy, fx * fx + fy * fy, fx * dxh + fy * dyh)
    s = tuple((1.0 - w) * a + b for a, b in zip(ctl.wind_sums, new))
    ctl.wind_sums = s
    n, shh, shdx, shdy, shvx, shvy, svv, svd = s
    shh = ops.maximum(shh, 1e-12)
    num = (shdx * shvx + shdy * shvy) / shh - svd
    den = svv - (shvx * shvx + shvy * shvy) / shh + V0_M2_S2 * n
    k = ctl.wind_k = ops.clip(num / ops.maximum(den, 1e-12), 0.0, K_MAX_1_S)
    px, py = dxh + k * vx, dyh + k * vy
    if not isinstance(t, float):
        on = t > 0.0
        px, py = ops.where(on, px, 0.0), ops.where(on, py, 0.0)
    return px, py


def brake(ctl, a_brake, push, tx, ty):
    """a_brake [m/s^2] less the push's component along the x/y plan's way to its target (tx, ty) [m]."""
    if push is None:
        return a_brake
    ops, sxy = ctl.ops, ctl.shape_xy
    ex, ey = tx - sxy.rx, ty - sxy.ry
    dist = ops.sqrt(ex * ex + ey * ey)
    par = (push[0] * ex + push[1] * ey) / ops.maximum(dist, DIST_EPS_M)
    par = ops.where(dist > DIST_EPS_M, ops.maximum(par, 0.0), 0.0)
    return ops.maximum(a_brake - par, ops.minimum(a_brake, FLOOR_M_S2))
