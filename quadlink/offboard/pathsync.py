"""After a freeze, the references go on *along the leg's plan path* (FreezeGovernor.recover, issue 14).

The recovery restarts z (StepShaper) and x/y (PlanarShaper) at the measured state, each on its own time-optimal
plan. After a freeze the two axes are no longer where the plan has them at the same moment: a freeze right after
lift-off holds a climb that outruns x/y (ArduPilot attitude (10, -10, -10), 0.6 s at 0.05: z 3.5 m/s as planned, x/y
0.9 m/s where the plan had 2 m/s), and the per-axis restart keeps that lead -- the vehicle climbs first and leaves
the path (1.11 m off, 0.26 m of it at the resume).

`PathSync` keeps the leg's plan path: the raw shapers' positions of the leg flown from its start at rest with the
nominal limits and the governor's per-tick limits, as fractions of the leg, fz (vertical) and fh (along the
horizontal start->target line). On that path fz = F(fh) (both rise monotonically). After a resume, each tick, the
axis ahead of the path (its fraction beyond what the path has at the other axis's fraction) gets a speed cap so that
it moves with the other:

    z ahead:   v_z  <= |Z| F'(fh) v_h / H - K_SYNC lead_m        (v_h: the x/y reference's speed along the line)
    x/y ahead: v_h  <= H G'(fz) |v_z| / |Z| - K_SYNC lead_m      (G = F^-1)

lead_m the axis's lead in metres. The cap only slows the axis ahead (a shaper's v_max; the axis behind goes on at
its own limits), never below V_FLOOR_M_S. It compares the raw shapers with the raw plan, which lead what is flown
by the same stages.

The path costs nothing at the resume (session 11 built it there, ~26 ms in one tick, and on a loaded machine that
gap read as a new stall: the tick-rate watchdog aborted): it is generated while the leg is flown, PLAN_TICKS_PER_TICK
plan ticks per control tick from the leg's start (`grow`), so it runs that many times ahead of the flight and is
complete after 1 / PLAN_TICKS_PER_TICK of the leg's plan duration. A resume before that uses the part generated so
far: a fraction beyond it gets no cap (`caps`). Nominal flights generate it and never use it (their setpoints are
bit-identical: the plan runs on copies).
"""
from __future__ import annotations

import copy
import math
from bisect import bisect_left
from typing import Any

K_SYNC_1_S = 2.0          # the lead in metres closed at this rate [1/s] (on top of the other axis's pace)
MIN_AXIS_M = 0.5          # a leg whose horizontal or vertical move is shorter than this has nothing to synchronise
END_FRACTION = 0.995      # the sync ends once both axes are this far along the leg
PLAN_MAX_S = 60.0         # the plan path is generated for at most this long [s]
PLAN_TICKS_PER_TICK = 3   # plan ticks generated per control tick (a 10 m leg's 5.3 s plan: complete after 1.76 s)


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
    """The plan path of one leg from start = (x, y, z) to target [m] in fractions (fh, fz), and the speed cap that
    keeps the axis ahead on it (caps). `planned` generates it a few ticks at a time (grow), `of_points` takes a
    path given as points."""

    def __init__(self, start, target):
        sx, sy, sz0 = start
        tx, ty, tz = target
        self.start, self.target = start, target
        self.H = math.hypot(tx - sx, ty - sy)
        self.Z = tz - sz0
        self.u = ((tx - sx) / self.H, (ty - sy) / self.H) if self.H > 1e-9 else (0.0, 0.0)
        self.active = self.H >= MIN_AXIS_M and abs(self.Z) >= MIN_AXIS_M
        self.fh: list[float] = []
        self.fz: list[float] = []
        self.complete = True                        # nothing left to generate
        self.n_plan = 0
        # planned(): the plan's raw shapers, gravity, x/y budget, governor copy and the controller it sees
        self._qz: Any = None
        self._qxy: Any = None
        self._g, self._env, self._worst = 9.81, None, None
        self._gov: Any = None
        self._pctl: Any = None

    @classmethod
    def of_points(cls, start, target, hs, zs) -> PathSync:
        """The path through (h along the start->target line, z) [m], complete."""
        p = cls(start, target)
        if p.active:
            for h, z in zip(hs, zs):
                p._add(h, z)
        return p

    @classmethod
    def planned(cls, ctl, raw_z, raw_xy, start, limits, gov=None) -> PathSync:
        """The raw plan of the leg from `start` at rest to ctl.target, to be generated by grow(). ctl: the controller
        (its target, gravity, x/y budget: _envelope_float, budget_worst); raw_z, raw_xy: its raw shapers (copied,
        never stepped); limits = (z up, z down, z speed, x/y accel, x/y speed) the shapers' nominal limits; gov: a
        FreezeGovernor whose per-tick limits the flight applies (a copy of it, not recovering and planning nothing
        itself, limits the plan's shapers each tick the same way)."""
        p = cls(start, ctl.target)
        if not p.active:
            return p
        sx, sy, sz0 = start
        p.complete = False
        qz, qxy = _fresh(raw_z, ("smooth",)), _fresh(raw_xy, ("smooth_x", "smooth_y"))
        qz.a_max, qz.a_neg, qz.v_max = limits[0], limits[1], limits[2]
        qxy.a_max, qxy.v_max = limits[3], limits[4]
        if getattr(qz, "a_brake_up", None) is not None:
            qz.a_brake_up = 0.0
        qz.reset(sz0, 0.0)
        qxy.reset(sx, sy, 0.0, 0.0)
        p._qz, p._qxy = qz, qxy
        p._g = ctl.c.gravity_m_s2
        p._env = getattr(ctl, "_envelope_float", None)
        p._worst = getattr(ctl, "budget_worst", None)
        if gov is not None:
            p._gov, p._pctl = copy.copy(gov), _PlanCtl(ctl, qz, qxy)
            p._gov.recovering = False
            p._gov.planner = False
        p._append()
        return p

    def _append(self):
        sx, sy, _ = self.start
        ux, uy = self.u
        self._add((self._qxy.rx - sx) * ux + (self._qxy.ry - sy) * uy, self._qz.r)

    def _add(self, h, z):
        fh, fz = h / self.H, (z - self.start[2]) / self.Z
        # the running maximum: a plan's fraction of the leg never goes back
        self.fh.append(fh if not self.fh or fh > self.fh[-1] else self.fh[-1])
        self.fz.append(fz if not self.fz or fz > self.fz[-1] else self.fz[-1])

    def grow(self, n: int) -> None:
        """Generate up to n more plan ticks (the raw shapers' copies stepped with the governor copy's limits and the
        x/y budget as controller.update_position gives it); complete once the plan is at rest at the target."""
        if self.complete:
            return
        qz, qxy = self._qz, self._qxy
        tx, ty, tz = self.target
        env, worst = self._env, self._worst
        for _ in range(n):
            if self.complete:
                return
            if self._gov is not None:
                self._gov.apply(self._pctl)
            qz.step(tz)
            budget = env(self._g + qz.a) if env is not None else None
            moving = abs(qz.v) > 1e-3 or abs(tz - qz.r) > 1e-3
            qxy.step(tx, ty, budget, worst if (moving and worst is not None) else budget)
            self._append()
            self.n_plan += 1
            if (not moving and math.hypot(tx - qxy.rx, ty - qxy.ry) < 1e-3 and math.hypot(qxy.vx, qxy.vy) < 1e-3) \
                    or self.n_plan * qz.dt >= PLAN_MAX_S:
                self.complete = True

    def fractions(self, rx, ry, rz, vx, vy, vz):
        """(fh, fz, v_h, v_z toward the target) of a reference state [m, m/s]."""
        sx, sy, sz0 = self.start
        ux, uy = self.u
        s = 1.0 if self.Z >= 0.0 else -1.0
        return (((rx - sx) * ux + (ry - sy) * uy) / self.H, (rz - sz0) / self.Z, vx * ux + vy * uy, s * vz)

    def _covered(self, f, fs) -> bool:
        """The path generated so far reaches fraction f of this axis (or is complete)."""
        return self.complete or (len(fs) > 1 and f <= fs[-1])

    def caps(self, rx, ry, rz, vx, vy, vz, v_floor):
        """(z speed cap, x/y speed cap) [m/s], None where the axis is not ahead of the path (or the path generated
        so far does not reach the other axis's fraction yet)."""
        if not self.active or len(self.fh) < 2:
            return None, None
        fh, fz, vh, vz_t = self.fractions(rx, ry, rz, vx, vy, vz)
        H, aZ = self.H, abs(self.Z)
        if self._covered(fh, self.fh):
            fz_path, dfz = interp(fh, self.fh, self.fz)
            lead_z = (fz - fz_path) * aZ
            if lead_z > 0.0 and fz < 1.0:
                return max(aZ * dfz * max(vh, 0.0) / H - K_SYNC_1_S * lead_z, v_floor), None
        if self._covered(fz, self.fz):
            fh_path, dfh = interp(fz, self.fz, self.fh)
            lead_h = (fh - fh_path) * H
            if lead_h > 0.0 and fh < 1.0:
                return None, max(H * dfh * max(vz_t, 0.0) / aZ - K_SYNC_1_S * lead_h, v_floor)
        return None, None

    def done(self, rx, ry, rz) -> bool:
        if not self.active:
            return True
        fh, fz, _, _ = self.fractions(rx, ry, rz, 0.0, 0.0, 0.0)
        return fh >= END_FRACTION and fz >= END_FRACTION
