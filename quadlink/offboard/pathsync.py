"""After a freeze, the references go on *along the interrupted plan's path* (FreezeGovernor.recover, issue 14).

The recovery restarts z (StepShaper) and x/y (PlanarShaper) at the measured state, each on its own time-optimal
plan. After a freeze the two axes are no longer where the plan has them at the same moment: a freeze right after
lift-off holds a climb that outruns x/y (ArduPilot attitude (10, -10, -10), 0.6 s at 0.05: z 3.5 m/s as planned, x/y
0.9 m/s where the plan had 2 m/s), and the per-axis restart keeps that lead -- the vehicle climbs first and leaves
the path (1.11 m off, 0.26 m of it at the resume).

`PathSync` keeps the leg's plan path: the raw shapers' positions of the leg flown from its start at rest with the
nominal limits (`plan_path`), as fractions of the leg, fz (vertical) and fh (along the horizontal start->target line).
On that path fz = F(fh) (both rise monotonically). After a resume, each tick, the axis ahead of the path (its
fraction beyond what the path has at the other axis's fraction) gets a speed cap so that it moves with the other:

    z ahead:   v_z  <= |Z| F'(fh) v_h / H - K_SYNC lead_m        (v_h: the x/y reference's speed along the line)
    x/y ahead: v_h  <= H G'(fz) |v_z| / |Z| - K_SYNC lead_m      (G = F^-1)

lead_m the axis's lead in metres. The cap only slows the axis ahead (a shaper's v_max; the axis behind goes on at
its own limits), never below V_FLOOR_M_S. It compares the raw shapers with the raw plan, which lead what is flown
by the same stages. Only after a freeze (recover()): nominal flights do not construct one (bit-identical).
"""
from __future__ import annotations

import copy
import math
from bisect import bisect_left

K_SYNC_1_S = 2.0          # the lead in metres closed at this rate [1/s] (on top of the other axis's pace)
MIN_AXIS_M = 0.5          # a leg whose horizontal or vertical move is shorter than this has nothing to synchronise
END_FRACTION = 0.995      # the sync ends once both axes are this far along the leg
PLAN_MAX_S = 60.0         # the plan path is generated for at most this long [s]


def _fresh(raw, attrs):
    """A shallow copy of a raw shaper with its moving averages off and no pre-roll (the plan's geometry only)."""
    q = copy.copy(raw)
    for a in attrs:
        setattr(q, a, None)
    q.preroll = q.pending = 0
    return q


class _PlanCtl:
    """The controller as the plan's governor sees it: its own attributes, the plan's shapers."""

    def __init__(self, ctl, qz, qxy):
        self.__dict__.update(_ctl=ctl, shape_z=qz, shape_xy=qxy)

    def __getattr__(self, name):
        return getattr(self.__dict__["_ctl"], name)


def plan_path(ctl, raw_z, raw_xy, start, limits, gov=None, at=None) -> tuple[list, list, list]:
    """(t [s], horizontal distance along start->target [m], vertical position [m]) of the raw plan of the leg
    from `start` = (x, y, z) to ctl.target, with `limits` = (z up, z down, z speed, x/y accel, x/y speed) the
    shapers' nominal limits; the x/y budget as controller.update_position gives it (the tilt room at the vertical
    reference's acceleration, the worst case braking while z moves). at: the raw shapers' state to go on from,
    (z, v_z, x, y, v_x, v_y) [m, m/s] (the interrupted plan's last tick; None: `start` at rest). gov: a
    FreezeGovernor whose per-tick limits the flight applies (a copy of it, not recovering, limits the plan's shapers
    each tick the same way)."""
    tx, ty, tz = ctl.target
    sx, sy, sz0 = start
    H = math.hypot(tx - sx, ty - sy)
    ux, uy = ((tx - sx) / H, (ty - sy) / H) if H > 1e-9 else (0.0, 0.0)
    qz, qxy = _fresh(raw_z, ("smooth",)), _fresh(raw_xy, ("smooth_x", "smooth_y"))
    qz.a_max, qz.a_neg, qz.v_max = limits[0], limits[1], limits[2]
    qxy.a_max, qxy.v_max = limits[3], limits[4]
    if getattr(qz, "a_brake_up", None) is not None:
        qz.a_brake_up = 0.0
    if at is None:
        qz.reset(sz0, 0.0)
        qxy.reset(sx, sy, 0.0, 0.0)
    else:
        qz.reset(at[0], at[1])
        qxy.reset(at[2], at[3], at[4], at[5])
    g = ctl.c.gravity_m_s2
    env = getattr(ctl, "_envelope_float", None)
    worst = getattr(ctl, "budget_worst", None)
    ts, hs, zs = [0.0], [(qxy.rx - sx) * ux + (qxy.ry - sy) * uy], [qz.r]
    dt = qz.dt
    pgov = pctl = None
    if gov is not None:
        pgov, pctl = copy.copy(gov), _PlanCtl(ctl, qz, qxy)
        pgov.recovering, pgov.sync = False, None
    for k in range(int(PLAN_MAX_S / dt)):
        if pgov is not None:
            pgov.apply(pctl)
        qz.step(tz)
        budget = env(g + qz.a) if env is not None else None
        moving = abs(qz.v) > 1e-3 or abs(tz - qz.r) > 1e-3
        qxy.step(tx, ty, budget, worst if (moving and worst is not None) else budget)
        ts.append((k + 1) * dt)
        hs.append((qxy.rx - sx) * ux + (qxy.ry - sy) * uy)
        zs.append(qz.r)
        if not moving and math.hypot(tx - qxy.rx, ty - qxy.ry) < 1e-3 and math.hypot(qxy.vx, qxy.vy) < 1e-3:
            break
    return ts, hs, zs


def _monotone(fs):
    """The running maximum of fs (a plan's fraction of the leg never goes back)."""
    out, m = [], -math.inf
    for f in fs:
        m = f if f > m else m
        out.append(m)
    return out


def interp(x, xs, ys):
    """ys at x on the polyline (xs nondecreasing), clamped at the ends; and its slope dy/dx there (0 where flat)."""
    n = len(xs)
    if x <= xs[0]:
        i = 1
    elif x >= xs[-1]:
        i = n - 1
    else:
        i = max(bisect_left(xs, x), 1)
    # a flat stretch of xs (one axis at rest while the other moves): step over it to a segment with a slope
    j = i
    while j < n - 1 and xs[j] - xs[j - 1] <= 1e-12:
        j += 1
    x0, x1, y0, y1 = xs[j - 1], xs[j], ys[j - 1], ys[j]
    if x1 - x0 <= 1e-12:
        return (ys[-1] if x >= xs[-1] else ys[0]), 0.0
    slope = (y1 - y0) / (x1 - x0)
    xc = min(max(x, xs[0]), xs[-1])
    return y0 + slope * (xc - x0), slope


class PathSync:
    """The plan path of one leg in fractions (fh, fz), and the speed cap that keeps the axis ahead on it."""

    def __init__(self, start, target, hs, zs):
        sx, sy, sz0 = start
        tx, ty, tz = target
        self.start, self.target = start, target
        self.H = math.hypot(tx - sx, ty - sy)
        self.Z = tz - sz0
        self.u = ((tx - sx) / self.H, (ty - sy) / self.H) if self.H > 1e-9 else (0.0, 0.0)
        self.fh = _monotone([h / self.H for h in hs]) if self.H > 1e-9 else []
        self.fz = _monotone([(z - sz0) / self.Z for z in zs]) if abs(self.Z) > 1e-9 else []
        self.active = self.H >= MIN_AXIS_M and abs(self.Z) >= MIN_AXIS_M and len(hs) > 2
        self.n_capped = 0

    def fractions(self, rx, ry, rz, vx, vy, vz):
        """(fh, fz, v_h, v_z toward the target) of a reference state [m, m/s]."""
        sx, sy, sz0 = self.start
        ux, uy = self.u
        s = 1.0 if self.Z >= 0.0 else -1.0
        return (((rx - sx) * ux + (ry - sy) * uy) / self.H, (rz - sz0) / self.Z, vx * ux + vy * uy, s * vz)

    def caps(self, rx, ry, rz, vx, vy, vz, v_floor):
        """(z speed cap, x/y speed cap) [m/s], None where the axis is not ahead of the path."""
        fh, fz, vh, vz_t = self.fractions(rx, ry, rz, vx, vy, vz)
        H, aZ = self.H, abs(self.Z)
        fz_path, dfz = interp(fh, self.fh, self.fz)
        lead_z = (fz - fz_path) * aZ
        if lead_z > 0.0 and fz < 1.0:
            return max(aZ * dfz * max(vh, 0.0) / H - K_SYNC_1_S * lead_z, v_floor), None
        fh_path, dfh = interp(fz, self.fz, self.fh)
        lead_h = (fh - fh_path) * H
        if lead_h > 0.0 and fh < 1.0:
            return None, max(H * dfh * max(vz_t, 0.0) / aZ - K_SYNC_1_S * lead_h, v_floor)
        return None, None

    def done(self, rx, ry, rz) -> bool:
        fh, fz, _, _ = self.fractions(rx, ry, rz, 0.0, 0.0, 0.0)
        return fh >= END_FRACTION and fz >= END_FRACTION
