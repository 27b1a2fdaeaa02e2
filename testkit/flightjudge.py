"""Judging a flight of the matrix (issue 14's criteria; the module docstring of testkit/flightmatrix.py has them):
the offline closed loop of the same step as the yardstick (`offline`, `offline_own`), the distance of a flown path
to a reference path (`path_deviation`), the pass/fail judgement (`judge`) and the table row (`row`)."""
from __future__ import annotations

import math

import numpy as np

from testkit.flightcase import MOVING_M, Case, Outcome, is_freeze, parse_step, start_height

_OFFLINE_CACHE: dict = {}


def offline(step: str, gains=None, airframe=None):
    """(per-axis metrics, (n,3) paper-frame trajectory) of `quadlink simulate` for this step: its default gains
    (the paper's) or `gains`, sat switching (what `quadlink fly` flies attitude/rates with), on quadlink's default
    airframe (the OS4) or `airframe` (`quadlink simulate --airframe`)."""
    from quadlink.analysis import metrics
    from quadlink.core.frames import flip_vec
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.sim.closedloop import simulate
    key = (step, None if gains is None else repr(gains), None if airframe is None else repr(airframe))
    if key in _OFFLINE_CACHE:
        return _OFFLINE_CACHE[key]
    ned, yaw = parse_step(step)
    g = gains or load_gains()
    if g.function == "sign":
        g = g.replace(function="sat")        # what `quadlink fly` flies attitude/rates with (--switch auto)
    tgt = flip_vec(ned)
    res = simulate(airframe or load_airframe(), g, tgt, 20.0, yaw_rad=math.radians(-(yaw or 0.0)))
    m = metrics.sim_metrics(res)
    traj = np.column_stack([res.col("x"), res.col("y"), res.col("z")])
    _OFFLINE_CACHE[key] = (m, traj)
    return m, traj


def _arg(args: list, name: str):
    return args[args.index(name) + 1] if name in args[:-1] else None


def vehicle_airframe(case: Case):
    """The Airframe of the vehicle this case flies when it is not quadlink's default one, else None: the file of
    `--vehicle-arg=--airframe FILE`, or the RotorPy vehicle of `--physics rotorpy` as sim_vehicle derives it
    (sim_vehicle.physics_rotorpy.airframe_from_rotorpy, --rotorpy-param applied; RotorPy's aerodynamics and its own
    attitude/rate controllers are not in quadlink's offline model). The judge's settling yardstick is then the
    offline flight of *this* airframe: the issue's "offline quadlink simulate of the same step" on the same vehicle
    (docs/history/flying-real-vehicles-sessions.md 11.11)."""
    args = list(case.vehicle_args)
    if _arg(args, "--physics") == "rotorpy":
        from sim_vehicle.physics_rotorpy import DEFAULT_VEHICLE, airframe_from_rotorpy, quad_params
        name = _arg(args, "--rotorpy-vehicle") or DEFAULT_VEHICLE
        over = [args[i + 1].split("=", 1) for i, a in enumerate(args[:-1]) if a == "--rotorpy-param"]
        return airframe_from_rotorpy(name, quad_params(name, tuple((k, float(v)) for k, v in over)))
    path = _arg(args, "--airframe")
    if path is not None:
        from quadlink.core.params import load_airframe
        return load_airframe(path)
    return None


def flown_gains(case: Case):
    """The Gains `quadlink fly` flew in this case: --gains NAME|FILE from its fly_args, else fly's default for
    the output (robust_inner for attitude/rates), --law applied, sat for a sign file (fly's --switch auto)."""
    from quadlink.cli.fly import DEFAULT_GAINS
    from quadlink.core.params import load_gains
    args = list(case.fly_args)
    name = args[args.index("--gains") + 1] if "--gains" in args[:-1] else DEFAULT_GAINS[case.output]
    g = load_gains(name)
    if "--law" in args[:-1]:
        g = g.replace(law=args[args.index("--law") + 1])
    return g.replace(function="sat") if g.function == "sign" else g


_OWN: dict = {}


def offline_own(case: Case):
    """offline() of the case's step with the gains the flight flew (flown_gains) on the case's vehicle
    (vehicle_airframe), cached per gains set and vehicle."""
    g = flown_gains(case)
    af = vehicle_airframe(case)
    key = (case.step, repr(g), None if af is None else repr(af))
    if key not in _OWN:
        _OWN[key] = offline(case.step, g, af)
    return _OWN[key]


def path_deviation(points, path) -> float:
    """Max over points of the distance to the polyline `path` (both (n, 3))."""
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    worst = 0.0
    for chunk in np.array_split(points, max(1, len(points) // 256)):
        ap = chunk[:, None, :] - a[None, :, :]
        tt = np.clip(np.einsum("kij,ij->ki", ap, ab) / L2, 0.0, 1.0)
        d = ap - tt[..., None] * ab[None, :, :]
        dist = np.sqrt(np.einsum("kij,kij->ki", d, d)).min(axis=1)
        worst = max(worst, float(dist.max()))
    return worst


def judge(o: Outcome, *, max_overshoot_pct: float = 5.0, max_settling_ratio: float = 1.6,
          max_path_dev_m: float = 1.0) -> Outcome:
    """Fill o.failures (empty = pass), o.offline and o.offline_own.

    The settling yardstick is `quadlink simulate`'s own default (the paper's gains, sat): the issue's "1.6 x the
    offline quadlink simulate settling of the same step", one fixed reference for every gain set a flight may
    fly (a yardstick that moved with the flown gains would pass a slower gain set more easily), on the vehicle's
    own airframe when the case flies another one (vehicle_airframe; the default airframe's ratio is row()'s
    *_ratio_default). The ratio to the
    same step offline with the flown gains (robust_inner by default) is reported beside it (row(): *_ratio_own)."""
    m = o.metrics
    af = vehicle_airframe(o.case)
    off, _ = offline(o.case.step, airframe=af)
    o.offline = {a: off[a] for a in "xyz"}
    # the default airframe's offline beside it (the ratio the matrix printed before 11.11, for a vehicle that is not it)
    o.offline_default = {a: offline(o.case.step)[0][a] for a in "xyz"} if af is not None else {}
    try:
        own, _ = offline_own(o.case)
        o.offline_own = {a: own[a] for a in "xyz"}
    except (ValueError, OSError, KeyError):          # a gains file the offline loop cannot load: not reported
        o.offline_own = {}
    if o.rc != 0:
        o.failures.append(f"exit {o.rc}: {m.get('reason') if m else o.log_tail[-300:]}")
    if not m:
        o.failures.append("no metrics.json")
        return o
    if start_height(o.case.step) > 0:
        # a step from altitude is the flight's second leg: metrics.json's per-axis figures are of the whole
        # flight, its legs[] has the leg's overshoot (no per-axis settling)
        leg = (m.get("legs") or [{}])[-1]
        size = math.sqrt(sum(v * v for v in parse_step(o.case.step)[0]))
        os_m = leg.get("overshoot_m")
        if not is_freeze(o.case.condition) and (os_m is None or os_m > max_overshoot_pct / 100 * size):
            o.failures.append(f"leg overshoot {os_m} m > {max_overshoot_pct:g} % of {size:.2f} m")
    for a in "xyz" if start_height(o.case.step) == 0 else ():
        fa, oa = m.get(a) or {}, off[a]
        if abs(oa.get("step") or 0.0) < MOVING_M:
            continue
        if is_freeze(o.case.condition):
            continue                        # a frozen controller: the path is what is judged (below)
        os_pct = fa.get("overshoot_pct")
        if os_pct is None or os_pct > max_overshoot_pct:
            o.failures.append(f"{a} overshoot {os_pct} % > {max_overshoot_pct:g} %")
        ts, to = fa.get("settling_time_s"), oa.get("settling_time_s")
        if ts is None or to is None or ts > max_settling_ratio * to:
            o.failures.append(f"{a} settling {ts} s > {max_settling_ratio:g} x offline {to} s")
    if is_freeze(o.case.condition):
        if o.path_dev_m is None or o.path_dev_m > max_path_dev_m:
            o.failures.append(f"path deviation {o.path_dev_m} m > {max_path_dev_m:g} m")
    return o


def row(o: Outcome) -> dict:
    m = o.metrics or {}
    d = {"case": o.case.name, "ok": o.ok, "rc": o.rc, "wall_s": round(o.wall_s, 1)}
    for a in "xyz":
        fa, oa = m.get(a) or {}, o.offline.get(a) or {}
        if abs(oa.get("step") or 0.0) < MOVING_M:
            continue
        d[f"{a}_os"] = fa.get("overshoot_pct")
        ts, to = fa.get("settling_time_s"), oa.get("settling_time_s")
        d[f"{a}_ts"] = ts
        d[f"{a}_ratio"] = (ts / to) if ts and to else None
        too = (o.offline_own.get(a) or {}).get("settling_time_s")
        d[f"{a}_ratio_own"] = (ts / too) if ts and too else None
        tod = (getattr(o, "offline_default", {}).get(a) or {}).get("settling_time_s")
        d[f"{a}_ratio_default"] = (ts / tod) if ts and tod else None
    d["flips"] = m.get("max_flips_per_s")
    d["path_dev_m"] = o.path_dev_m
    d["path_dev_offline_m"] = o.path_dev_offline_m
    d["failures"] = o.failures
    return d
