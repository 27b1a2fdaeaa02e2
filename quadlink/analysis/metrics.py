"""Step-response metrics (Table I of the paper) and chattering figures, plus the shared Table I formatter.

Definitions (docs/control.md, "Metrics"), for a step from y0 = y(0) to the target y_f, step = y_f - y0:
  rise_time_s      time from the first crossing of y0 + 10 % step to the first crossing of y0 + 90 % step
                   (linear interpolation between samples); null if 90 % is never reached.
  overshoot_pct    100 * max(0, peak excursion beyond y_f in the step's direction) / |step|.
  settling_time_s  the time after which |y - y_f| stays <= 2 % |step| until the end of the record
                   (interpolated entry into the band); null when the record ends outside the band
                   ("never settles").
  A run flagged as diverged gets null for all three.
  peak_time_s, final_error  for context.
Chattering: sign flips per second of each sliding variable (a sign change between consecutive controller
ticks; exact zeros skipped) and the RMS of dU_i/dt (finite differences at the controller rate).

Works on plain arrays, so the same functions serve the offline loop (SimResult) and flown telemetry.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

BAND = 0.02          # settling band, fraction of |step|
RISE_LO, RISE_HI = 0.1, 0.9

# The paper's Table I (Sec. IV), verbatim.
PAPER_TABLE_I = {
    "x": {"rise_time_s": 1.0, "overshoot_pct": 15.2, "settling_time_s": 10.0},
    "y": {"rise_time_s": 1.55, "overshoot_pct": 31.03, "settling_time_s": 10.0},
    "z": {"rise_time_s": 0.29, "overshoot_pct": 15.96, "settling_time_s": 2.0},
}


def _crossing_time(t, u, level):
    """First time the normalized response u (0 -> 1) reaches `level`, interpolated; None if never."""
    idx = np.flatnonzero(u >= level)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    u0, u1 = u[i - 1], u[i]
    f = (level - u0) / (u1 - u0) if u1 != u0 else 0.0
    return float(t[i - 1] + f * (t[i] - t[i - 1]))


def step_metrics(t, y, target, y0=None, band=BAND, diverged: bool = False) -> dict:
    """Rise (10-90 %), overshoot (%), settling (2 % band) of one axis; see the module docstring."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 2:
        raise ValueError(f"step_metrics needs two 1-D arrays of equal length >= 2, got {t.shape} and {y.shape}")
    y0 = float(y[0]) if y0 is None else float(y0)
    step = float(target) - y0
    out = {"rise_time_s": None, "overshoot_pct": None, "settling_time_s": None, "peak_time_s": None,
           "final_error": float(y[-1] - target) if math.isfinite(y[-1]) else None, "step": step}
    if diverged:                              # a run that diverged has no step response to speak of
        return out
    if step == 0.0 or not np.all(np.isfinite(y)):
        if step == 0.0:
            out["overshoot_pct"] = 0.0
        return out
    u = (y - y0) / step                       # normalized: 0 at start, 1 at target
    t10, t90 = _crossing_time(t, u, RISE_LO), _crossing_time(t, u, RISE_HI)
    if t10 is not None and t90 is not None:
        out["rise_time_s"] = t90 - t10
    ipk = int(np.argmax(u))
    out["overshoot_pct"] = max(0.0, float(u[ipk] - 1.0)) * 100.0
    out["peak_time_s"] = float(t[ipk])
    outside = np.abs(u - 1.0) > band
    if not diverged and not outside[-1]:
        idx = np.flatnonzero(outside)
        if idx.size == 0:
            out["settling_time_s"] = float(t[0])
        else:
            i = int(idx[-1])                  # last sample outside; the band is entered between i and i+1
            e0, e1 = abs(u[i] - 1.0), abs(u[i + 1] - 1.0)
            f = (e0 - band) / (e0 - e1) if e0 != e1 else 1.0
            out["settling_time_s"] = float(t[i] + f * (t[i + 1] - t[i]))
    return out


def sign_flips_per_s(t, s) -> float:
    """Sign changes per second of a sliding variable s(t) (zeros skipped)."""
    s = np.asarray(s, dtype=float)
    t = np.asarray(t, dtype=float)
    sg = np.sign(s[np.isfinite(s)])
    sg = sg[sg != 0]
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    if span <= 0 or sg.size < 2:
        return 0.0
    return float(np.count_nonzero(sg[1:] != sg[:-1]) / span)


def rms_rate(t, u) -> float:
    """RMS of du/dt by finite differences."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if t.size < 2:
        return 0.0
    d = np.diff(u) / np.diff(t)
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d * d))) if d.size else 0.0


def chattering(t, sliding: Mapping[str, Sequence[float]], controls: Mapping[str, Sequence[float]]) -> dict:
    """{'sign_flips_per_s': {name: f}, 'rms_dU_dt': {name: r}} for the given sliding variables and inputs."""
    return {"sign_flips_per_s": {k: sign_flips_per_s(t, v) for k, v in sliding.items()},
            "rms_dU_dt": {k: rms_rate(t, v) for k, v in controls.items()}}


def response_metrics(t, positions, target, start=None, diverged: bool = False) -> dict:
    """{'x': step_metrics, 'y': ..., 'z': ...} for an (n, 3) array of paper-frame positions (x, y, z)."""
    p = np.asarray(positions, dtype=float)
    start = p[0] if start is None else start
    return {ax: step_metrics(t, p[:, i], target[i], start[i], diverged=diverged) for i, ax in enumerate("xyz")}


def sim_metrics(res) -> dict:
    """Metrics of a quadlink.sim.closedloop.SimResult: per-axis step metrics, chattering, peak tilt and a summary."""
    t = res.col("t")
    pos = np.column_stack([res.col("x"), res.col("y"), res.col("z")])
    out = response_metrics(t, pos, res.target, diverged=res.diverged)
    names = {"s2": "s2_roll", "s4": "s4_pitch", "s6": "s6_yaw", "s8": "s8_z", "sx": "s_x", "sy": "s_y"}
    out["chattering"] = chattering(t, {v: res.col(k) for k, v in names.items()},
                                   {k: res.col(k) for k in ("U1", "U2", "U3", "U4")})
    tilt = np.degrees(np.arccos(np.clip(np.cos(res.col("phi")) * np.cos(res.col("theta")), -1.0, 1.0)))
    out["peak_tilt_deg"] = float(np.nanmax(tilt)) if tilt.size else None
    out["diverged"] = bool(res.diverged)
    out["notes"] = list(res.notes)
    out["duration_s"] = float(t[-1]) if t.size else 0.0
    return out


# --- Table I, several ways ------------------------------------------------------------------------------
_COLS = (("rise_time_s", "rise time [s]", "{:.2f}"), ("overshoot_pct", "peak overshoot [%]", "{:.2f}"),
         ("settling_time_s", "settling time [s]", "{:.2f}"))


def _cell(v, fmt):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt.format(v)


def format_table(rows: Mapping[str, Mapping[str, Mapping]], title: str | None = None) -> str:
    """Table I with one column group per metric and one column per source, e.g.

        format_table({"paper": PAPER_TABLE_I, "ours": metrics, "bang-bang": bounds})

    rows: source name -> {'x'|'y'|'z': {rise_time_s, overshoot_pct, settling_time_s}} (extra keys ignored,
    missing axes or None values print as '-'). Returns the text (no trailing newline)."""
    sources = list(rows)
    w = max([7] + [len(s) for s in sources]) + 1
    groups = []
    for key, label, _ in _COLS:
        width = len(sources) * (w + 1) - 1
        groups.append(label.center(width))
    lines = []
    if title:
        lines.append(title)
    lines.append("      | " + " | ".join(groups))
    lines.append("axis  | " + " | ".join(" ".join(s.rjust(w) for s in sources) for _ in _COLS))
    lines.append("------+-" + "-+-".join("-" * len(g) for g in groups))
    for ax in "xyz":
        cells = []
        for key, _, fmt in _COLS:
            cells.append(" ".join(_cell((rows[s].get(ax) or {}).get(key), fmt).rjust(w) for s in sources))
        lines.append(f"{ax.upper():<5} | " + " | ".join(cells))
    return "\n".join(lines)


def format_table_markdown(rows: Mapping[str, Mapping[str, Mapping]]) -> str:
    """The same table as GitHub markdown (for README / docs)."""
    sources = list(rows)
    head = "| axis | " + " | ".join((label.replace("peak ", "") + " " + s) if i == 0 else s
                                    for _, label, _ in _COLS for i, s in enumerate(sources)) + " |"
    sep = "|---|" + "---:|" * (len(sources) * len(_COLS))
    lines = [head, sep]
    for ax in "xyz":
        cells = [_cell((rows[s].get(ax) or {}).get(key), fmt) for key, _, fmt in _COLS for s in sources]
        lines.append(f"| {ax.upper()} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
