"""Time-optimal (bang-bang) lower bounds per axis under the vehicle's thrust and tilt limits.

Derivation (docs/control.md, "Bang-bang bound"). Treat the vehicle as a point mass whose specific force
f = U1/m along the body z axis is limited by 0 <= U1 <= T_max = 4 b w_max^2 (eq 19 at w_max) and whose
tilt is limited by tilt_max; attitude can turn instantly (a relaxation: the real rotation takes time, so
the bound only gets looser, never wrong).

* Vertical (z, world up): z'' = f cos(tilt) - g, so  -g <= z'' <= T_max/m - g.
  Up: accelerate at a_up = T_max/m - g, brake at a_dn = g (rotors off).  Down: the reverse.
* Horizontal at altitude hold (the issue's convention): f cos(tilt) = g, so |a_h| = g tan(tilt) <= g tan(tilt_max)
  (and also |a_h| <= sqrt((T_max/m)^2 - g^2), the thrust circle; the smaller one applies). For a move in
  x and y together the acceleration *vector* is what is bounded; rest to rest, the time-optimal path is
  then the straight line (project the motion on the displacement: a 1-D problem with the same bound),
  so x and y share one bound computed for the planar distance.
  (Climbing at the same time gives more thrust to tilt; the absolute horizontal limit is
  T_max/m sin(tilt_max). The bound reported is the altitude-hold one, as the paper's flights hold z
  once it has settled; docs/control.md discusses the difference.)

One axis, distance D > 0 from rest to rest, acceleration a1 toward the target and a2 braking (no speed
limit -- our shaper's speed limits are design choices, not physics):
    peak speed  v* = sqrt(2 D a1 a2 / (a1 + a2)),   switch at t1 = v*/a1,   arrival T = v*/a1 + v*/a2.
Metrics of that trajectory:
  * rise 10-90 %: the difference of the times it passes 0.1 D and 0.9 D;
  * overshoot 0 %;
  * settling (2 % band): a *true lower bound* for any admissible trajectory. To stay in the band after
    T_s the vehicle must be inside it at T_s with a speed it can still stop within D + 2 % D. The
    earliest such state is reached by the time-optimal trajectory that comes to rest at D + 2 % D,
    at the moment it passes D - 2 % D (its braking curve is exactly the feasibility boundary).
  * arrival_s: T, the minimum time to come to rest at the target.
"""
from __future__ import annotations

import math

from quadlink.analysis.metrics import BAND, RISE_HI, RISE_LO
from quadlink.core.params import Airframe


def _position(t, d, a1, a2):
    """Position at time t along the rest-to-rest bang-bang trajectory over distance d."""
    v = math.sqrt(2.0 * d * a1 * a2 / (a1 + a2))
    t1, T = v / a1, v / a1 + v / a2
    if t <= t1:
        return 0.5 * a1 * t * t
    if t >= T:
        return d
    return d - 0.5 * a2 * (T - t) ** 2


def _time_at(x, d, a1, a2):
    """Time the rest-to-rest trajectory over d passes position x (0 <= x <= d)."""
    v = math.sqrt(2.0 * d * a1 * a2 / (a1 + a2))
    t1, T = v / a1, v / a1 + v / a2
    x1 = 0.5 * a1 * t1 * t1
    if x <= x1:
        return math.sqrt(2.0 * x / a1)
    return T - math.sqrt(max(2.0 * (d - x) / a2, 0.0))


def axis_bound(distance_m: float, accel_toward_m_s2: float, accel_brake_m_s2: float, band: float = BAND) -> dict:
    """Bang-bang metrics for one axis (see the module docstring). distance may be negative (sign ignored)."""
    d = abs(float(distance_m))
    a1, a2 = float(accel_toward_m_s2), float(accel_brake_m_s2)
    if not (a1 > 0 and a2 > 0 and math.isfinite(a1) and math.isfinite(a2)):
        raise ValueError(f"bang-bang accelerations must be finite and > 0, got {a1!r}, {a2!r}")
    if d == 0.0:
        return {"rise_time_s": None, "overshoot_pct": 0.0, "settling_time_s": 0.0, "arrival_s": 0.0,
                "peak_speed_m_s": 0.0, "accel_m_s2": a1, "brake_m_s2": a2}
    v = math.sqrt(2.0 * d * a1 * a2 / (a1 + a2))
    rise = _time_at(RISE_HI * d, d, a1, a2) - _time_at(RISE_LO * d, d, a1, a2)
    d_far = d * (1.0 + band)                                   # come to rest at the far edge of the band ...
    settle = _time_at(d * (1.0 - band), d_far, a1, a2)          # ... and pass its near edge
    return {"rise_time_s": rise, "overshoot_pct": 0.0, "settling_time_s": settle, "arrival_s": v / a1 + v / a2,
            "peak_speed_m_s": v, "accel_m_s2": a1, "brake_m_s2": a2}


def limits(airframe: Airframe, tilt_max_deg: float) -> dict:
    """The acceleration limits the bound uses [m/s^2]."""
    g = airframe.gravity_m_s2
    f_max = airframe.thrust_max_N / airframe.mass_kg
    tilt = math.radians(tilt_max_deg)
    return {"up_m_s2": f_max - g, "down_m_s2": g,
            "horizontal_m_s2": min(g * math.tan(tilt), math.sqrt(max(f_max * f_max - g * g, 0.0))),
            "horizontal_climbing_m_s2": f_max * math.sin(tilt)}


def bounds(airframe: Airframe, tilt_max_deg: float, target, start=(0.0, 0.0, 0.0)) -> dict:
    """{'x': ..., 'y': ..., 'z': ..., 'limits': ...} time-optimal metrics from rest at start to rest at target.

    x and y share the planar straight-line bound (the acceleration vector is limited, not each axis);
    an axis that does not move gets settling 0 and no rise time."""
    lim = limits(airframe, tilt_max_deg)
    dx, dy, dz = (float(target[i]) - float(start[i]) for i in range(3))
    dh = math.hypot(dx, dy)
    a_h = lim["horizontal_m_s2"]
    out = {}
    for ax, d in (("x", dx), ("y", dy)):
        out[ax] = axis_bound(dh, a_h, a_h) if d != 0.0 else axis_bound(0.0, a_h, a_h)
    up, dn = lim["up_m_s2"], lim["down_m_s2"]
    out["z"] = axis_bound(dz, up, dn) if dz >= 0 else axis_bound(dz, dn, up)
    out["limits"] = lim
    return out
