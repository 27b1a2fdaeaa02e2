"""Flight report: metrics.json (the `quadlink simulate` schema), controller internals, plots.

metrics.json: {"x": {"rise_time_s", "overshoot_pct", "settling_time_s"}, "y": ..., "z": ..., plus "source",
"output", "autopilot", "target", ...}; keys x, y, z are the paper frame (z up), time from the step start on
the vehicle clock. The step metrics come from quadlink.analysis.metrics (shared with `simulate`), so the three rows of
"Table I three ways" are computed by one function.
internals.npz / internals.csv: every controller tick (flight.LOG_COLUMNS): state, U1..U4, commanded rotor
speeds, sliding variables s2..sy, errors, references, the setpoint sent, the phase, and the latency from the
telemetry datagram's receipt to the setpoint's send. internals.csv's header gives every column's unit
(`x[m]`, paper frame: x North, y West, z up); the .npz keeps the bare names.
Paths (waypoints, missions, trajectories): metrics.json has "legs" (per leg: target, time to arrive, hold,
and for a trajectory its tracking RMS and max error against the reference of the same vehicle time) and
"tracking_rms_m"; path.png draws the flown path against the reference (top view, altitude, error).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from quadlink.analysis.jsonsafe import finite_or_null
from quadlink.offboard.flight import LOG_COLUMNS, PHASE_CODE, FlightResult

AXES = ("x", "y", "z")
# the unit of every LOG_COLUMNS entry (internals.csv header); "1" = dimensionless (normalized thrust, phase code)
UNITS = {"t": "s", "phi": "rad", "p": "rad/s", "theta": "rad", "q": "rad/s", "psi": "rad", "r": "rad/s",
         "z": "m", "vz": "m/s", "x": "m", "vx": "m/s", "y": "m", "vy": "m/s", "U1": "N", "U2": "N m",
         "U3": "N m", "U4": "N m", "w1": "rad/s", "w2": "rad/s", "w3": "rad/s", "w4": "rad/s",
         "s2": "rad/s", "s4": "rad/s", "s6": "rad/s", "s8": "m/s", "sx": "m/s", "sy": "m/s", "z1": "rad",
         "z3": "rad", "z5": "rad", "z7": "m", "ex": "m", "ey": "m", "phi_ref": "rad", "theta_ref": "rad",
         "psi_ref": "rad", "xr": "m", "yr": "m", "zr": "m", "p_cmd": "rad/s", "q_cmd": "rad/s", "r_cmd": "rad/s",
         "thrust": "1", "phase": "1", "latency_us": "us", "t_tick": "s", "horizon_s": "s"}


def csv_header() -> str:
    """internals.csv's header: every column with its unit, e.g. t[s],phi[rad],...,latency[us]."""
    cols = []
    for name in LOG_COLUMNS:
        unit = UNITS.get(name, "1")
        base = name[:-3] if name.endswith("_us") else name[:-2] if name.endswith("_s") and name != "t" else name
        cols.append(f"{base}[{unit}]")
    return ",".join(cols)


def step_window(res: FlightResult):
    """(t from step start, log rows) of the step + hold phases."""
    log = res.log
    if res.t_step_s is None or log.shape[0] == 0:  # type: ignore[attr-defined]  # FlightResult.log: an ndarray
        return np.zeros(0), log[:0]
    ph = log[:, LOG_COLUMNS.index("phase")]
    t = log[:, 0]
    keep = (t >= res.t_step_s - 1e-9) & ((ph == PHASE_CODE["step"]) | (ph == PHASE_CODE["hold"]))
    return t[keep] - res.t_step_s, log[keep]


def axis_metrics(t, y, y0, target):
    """Step metrics of one axis via quadlink.analysis.metrics (shared with `quadlink simulate`)."""
    from quadlink.analysis import metrics
    return metrics.step_metrics(t, y, target, y0)


def flown_metrics(res: FlightResult) -> dict:
    t, rows = step_window(res)
    out = {}
    for i, ax in enumerate(AXES):
        col = rows[:, LOG_COLUMNS.index(ax)]
        y0 = res.start_xyz[i]
        tgt = res.target_xyz[i]
        out[ax] = finite_or_null(axis_metrics(t, col, y0, tgt))
    return out


def write_report(res: FlightResult, out_dir, *, output: str, airframe_name: str = "", extra: dict | None = None,
                 plots: bool = True):
    """Write metrics.json, internals.npz, internals.csv and plots into out_dir; returns the metrics dict."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    legs = list(getattr(res, "legs", None) or [])
    single_step = len(legs) <= 1 and all(leg["kind"] == "goto" for leg in legs)
    t, rows = step_window(res)
    # step metrics (Table I) describe one step; a path has per-leg metrics instead; a flight that ended (abort,
    # link guard) before two samples of its step has none, and the rest of the report is still written
    m = flown_metrics(res) if res.t_step_s is not None and single_step and t.size >= 2 else {}
    final = {}
    if rows.shape[0]:
        for i, ax in enumerate(AXES):
            final[ax] = float(rows[-1, LOG_COLUMNS.index(ax)] - res.start_xyz[i])
    doc = dict(m)
    doc.update({
        "source": "flown",
        "output": output,
        "autopilot": res.vehicle.autopilot if res.vehicle else None,
        "vehicle": res.vehicle.label if res.vehicle else None,
        "airframe": airframe_name,
        "target": list(np.subtract(res.target_xyz, res.start_xyz)) if res.target_xyz else None,
        "final_offset": final,
        "duration_s": float(t[-1]) if t.size else 0.0,
        "exit_code": res.code,
        "reason": res.reason,
        "link": res.stats,
    })
    if legs:
        legs = leg_geometry(res, legs)
        doc["legs"] = legs
        rms = [leg["tracking_rms_m"] for leg in legs if leg.get("tracking_rms_m") is not None]
        doc["tracking_rms_m"] = max(rms) if rms else None
    from quadlink.offboard.compensate import flips_per_s
    flips = flips_per_s(res.log, LOG_COLUMNS, res.t_step_s)
    doc["sliding_flips_per_s"] = flips                    # chattering: sign flips/s of s2..sy over step + hold
    # the ones whose switching reaches the rotors: with attitude/rates the autopilot closes the attitude loop,
    # so quadlink's s2, s4, s6 are only internal; with actuator all six act
    acting = ("s2", "s4", "s6", "s8", "sx", "sy") if output == "actuator" else ("s8", "sx", "sy")
    doc["max_flips_per_s"] = max(flips[k] for k in acting) if flips else None
    doc["max_flips_per_s_of"] = list(acting)
    if extra:
        doc.update(extra)
    (out / "metrics.json").write_text(json.dumps(finite_or_null(doc), indent=2) + "\n")
    np.savez_compressed(out / "internals.npz", log=res.log, columns=np.array(LOG_COLUMNS),
                        t_step_s=np.nan if res.t_step_s is None else res.t_step_s)
    header = csv_header()
    np.savetxt(out / "internals.csv", res.log, delimiter=",", header=header, comments="", fmt="%.9g")
    if rows.shape[0] and plots:
        _plots(t, rows, res, out, output)
        if not single_step:
            _path_plot(t, rows, res, out)
    return doc


def leg_geometry(res: FlightResult, legs: list) -> list:
    """Per goto leg, from the logged telemetry (paper frame, metres): overshoot_m (the farthest the vehicle went
    past the target along the leg's direction, during the leg and its hold) and cross_track_max_m (the largest
    distance from the straight line start -> target). Legs are returned as new dicts."""
    log = res.log
    if log.shape[0] == 0 or res.start_xyz is None:  # type: ignore[attr-defined]
        return [dict(leg) for leg in legs]
    t, ph = log[:, 0], log[:, LOG_COLUMNS.index("phase")]
    ix = [LOG_COLUMNS.index(a) for a in AXES]
    out = []
    for k, leg in enumerate(legs):
        leg = dict(leg)
        t0 = leg.get("t_start_s")
        if leg["kind"] != "goto" or t0 is None:
            out.append(leg)
            continue
        t1 = legs[k + 1]["t_start_s"] if k + 1 < len(legs) and legs[k + 1].get("t_start_s") is not None else math.inf
        sel = (t >= t0 - 1e-9) & (t < t1 - 1e-9) & ((ph == PHASE_CODE["step"]) | (ph == PHASE_CODE["hold"]))
        if not sel.any():
            out.append(leg)
            continue
        p = log[sel][:, ix]
        n, e, d = leg["target_ned_m"]
        tgt = np.array(res.start_xyz) + np.array((n, -e, -d))          # NED -> paper (x N, y W, z up)
        p0 = p[0]
        seg = tgt - p0
        length = float(np.linalg.norm(seg))
        if length < 1e-6:
            out.append(leg)
            continue
        u = seg / length
        along = (p - p0) @ u
        cross = np.linalg.norm((p - p0) - np.outer(along, u), axis=1)
        leg["overshoot_m"] = round(max(float(along.max()) - length, 0.0), 4)
        leg["cross_track_max_m"] = round(float(cross.max()), 4)
        out.append(leg)
    return out


def _path_plot(t, rows, res, out: Path) -> None:
    """path.png: the flown path against the controller's reference, NED relative to the start."""
    from quadlink.analysis import plots
    from quadlink.core.frames import flip_vec
    c = {name: rows[:, i] for i, name in enumerate(LOG_COLUMNS)}
    s = res.start_xyz
    pos = np.column_stack(flip_vec((c["x"] - s[0], c["y"] - s[1], c["z"] - s[2])))
    ref = np.column_stack(flip_vec((c["xr"] - s[0], c["yr"] - s[1], c["zr"] - s[2])))
    plots.plot_path(out / "path.png", t, pos, ref, title="Path against reference (NED, relative to the start)")


def _plots(t, rows, res, out: Path, output: str = "") -> None:
    """The same figures as `simulate` (quadlink.analysis.plots.write_figures), from the flown telemetry (positions
    relative to the start). U1..U4 / rotor speeds are the controller's (what the vehicle applied in
    actuator mode; in attitude/rates mode the vehicle's own attitude loop produced its torques)."""
    try:
        from quadlink.analysis import plots
    except ImportError:          # quadlink.analysis.plots not available: the report still has metrics and internals
        return
    c = {name: rows[:, i] for i, name in enumerate(LOG_COLUMNS)}
    s = res.start_xyz
    pos = np.column_stack([c["x"] - s[0], c["y"] - s[1], c["z"] - s[2]])
    ref = np.column_stack([c["xr"] - s[0], c["yr"] - s[1], c["zr"] - s[2]])
    plots.write_figures(out, t, pos, np.column_stack([c["phi"], c["theta"], c["psi"]]),
                        np.column_stack([c["U1"], c["U2"], c["U3"], c["U4"]]),
                        np.column_stack([c["w1"], c["w2"], c["w3"], c["w4"]]),
                        target=tuple(np.subtract(res.target_xyz, s)), position_reference=ref,
                        euler_reference=np.column_stack([c["phi_ref"], c["theta_ref"], c["psi_ref"]]),
                        title_suffix=f"(flown over MAVLink{', ' + output if output else ''})")
