"""The x/y feedback's braking share of the thrust vector while the z law asks for all of it [ours] (docs/control.md 11.15).

With an observer law the position loop inverts the thrust direction on the estimated envelope (radius f_max =
kappa_hat x the model's): the z law's vertical specific force is capped at fz_top = sqrt(f_max^2 - a_h^2) so that a
horizontal acceleration a_h stays available, and the tilt is then limited to what the circle leaves,
sqrt(f_max^2 - f_z^2) >= a_h. Until session 12, a_h = |a_r| + |d_hat|: the x/y reference's planned acceleration and the
disturbance estimate. The x/y *feedback* (the law's correction of a position error) got nothing whenever the z law
saturated -- and it saturates easily (k_sw,z 6.5 m/s^2 over a boundary layer of 0.07 m/s: a sag of a few cm asks for the
whole up margin). On a weak vehicle (T/W 1.11-1.16, a climb of 10 m at the ceiling for 5-9 s) or a slow-motor one (40 ms:
z sags after the climb's brake) the tilt was then the wind's tilt alone for seconds after the x/y plan had arrived, and
the arrival speed and the wind carried the vehicle 13-20 % past its target (issue 10's wider populations).

With xy_feedback_share_m_s2 = R > 0 (0 = off, bit for bit):

    b     = max(-(a_fb . v) / |v|, 0)          the feedback's deceleration along the vehicle's horizontal velocity v,
                                               a_fb = a - a_r + d_hat the law's command less feedforward and estimate
    top_R = sqrt(max(f_max^2 - (a_h + min(b, R))^2, (g/2)^2))
    fz_top = max(min(top_R, f_max), min(fz_top_0, g + a_z,plan))

i.e. (1) the feedback may stop the vehicle: its braking, up to R, has the thrust circle before the z law's catch-up, so
the tilt can always carry it; its pull *along* v (catching up with a plan ahead) waits as before; (2) never below the
vertical plan's own specific force g + a_z,plan (nor above the old cap fz_top_0): the x/y braking takes only from the z
feedback's catch-up beyond the plan, so a vehicle on its plans (the nominal step) flies as before; (3) b = 0 while the
vehicle falls (v_z < 0): there the z law's extra thrust brakes a descent, and taking it moves z past its target (a heavy
vehicle of the (-5, 5, -3) descents, seed 777 run 449: z 2.10 -> 5.90 % without this rule); climbing or at rest it
only costs z time. The cost to z is second
order on the circle, f_max - sqrt(f_max^2 - R^2) ~ R^2 / (2 f_max): 0.19 m/s^2 of a T/W 1.11 vehicle's 10.9 for R = 2.
Floats or (N,) arrays with per-vehicle gains (a vehicle with R = 0 gets fz_top_0).
"""
from __future__ import annotations

SPEED_EPS_M_S = 1e-6     # |v| floor of the projection [m/s]: a vehicle at rest has no velocity to brake (b -> 0 or |a_fb|)


def fz_top(ctl, f_max, axr, ayr, dxh, dyh, ax, ay, vx, vy, vz):
    """The z law's cap on the vertical specific force [m/s^2] on the thrust circle of radius f_max [m/s^2]: what it
    leaves after the x/y reference's acceleration (axr, ayr), the disturbance estimate (dxh, dyh) and, with
    xy_feedback_share_m_s2, the braking part of the x/y feedback in the command (ax, ay) (after the estimate is
    cancelled; all m/s^2) against the vehicle's horizontal velocity (vx, vy) [m/s], while its vz [m/s] >= 0."""
    ops, gz = ctl.ops, ctl.c.gravity_m_s2

    def circle(a_h):                                          # the vertical room the circle leaves, >= g/2
        return ops.minimum(ops.sqrt(ops.maximum(f_max * f_max - a_h * a_h, 0.25 * gz * gz)), f_max)

    ah = ops.sqrt(axr * axr + ayr * ayr) + ops.sqrt(dxh * dxh + dyh * dyh)
    top = circle(ah)
    share = ctl.gains.xy_feedback_share_m_s2
    if isinstance(share, float) and share == 0.0:
        return top
    fx, fy = ax + dxh - axr, ay + dyh - ayr                     # the feedback's part of the command
    speed = ops.maximum(ops.sqrt(vx * vx + vy * vy), SPEED_EPS_M_S)
    brake = ops.minimum(ops.maximum(-(fx * vx + fy * vy) / speed, 0.0), share)
    brake = ops.where(vz >= 0.0, brake, 0.0)                  # (3) not while the vehicle falls [m/s]
    return ops.maximum(circle(ah + brake), ops.minimum(top, gz + ctl.shape_z.a))
