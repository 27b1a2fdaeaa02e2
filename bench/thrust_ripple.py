"""What reaches the motors: the high-frequency content of the thrust setpoint `quadlink fly` sent, per flight.

    .venv/bin/python bench/matrix.py --conditions slow --fly-arg=--no-plots --out DIR      # real time: give the load
    .venv/bin/python bench/thrust_ripple.py DIR_BEFORE [DIR_AFTER ...]

For each flight directory (a `bench/matrix.py --out` directory holds one per case; a `quadlink fly --out` directory
is one) the thrust setpoint of internals.csv (`thrust`, on `t_tick`) over the step and the hold: its residual after a
0.1 s moving average (what is above ~10 Hz), RMS, in units of the normalized setpoint (0..1). Lockstep flights give
0.002-0.004; session 9 measured up to 0.11 on the slow link (50 Hz telemetry + 20 ms each way: the z loop's
boundary-layer slope turned each new sample into a thrust step, docs/offboard-loop.md 10.3). Several directories
are printed side by side, case by case, with the worst and the count of cases lower than in the first.
"""
from __future__ import annotations

import argparse
import csv
import logging
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink.offboard.tick import PHASE_CODE  # noqa: E402

_log = logging.getLogger("bench.thrust_ripple")
WINDOW_S = 0.1


def load(path: Path) -> dict:
    with open(path, newline="") as f:
        r = csv.reader(f)
        hdr = [re.sub(r"\[.*\]", "", h) for h in next(r)]
        rows = np.array([[float(x) for x in row] for row in r])
    return {h: rows[:, j] for j, h in enumerate(hdr)} if rows.size else {h: np.zeros(0) for h in hdr}


def ripple(t: np.ndarray, u: np.ndarray, window_s: float = WINDOW_S) -> float | None:
    """RMS of u minus its window_s moving average (edges of one window dropped); None if too short."""
    if t.size < 3:
        return None
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(window_s / dt))) if dt > 0 else 1
    if u.size <= 2 * n + 1:
        return None
    lp = np.convolve(u, np.ones(n) / n, mode="same")
    return float(np.sqrt(np.mean((u - lp)[n:-n] ** 2)))


def flight_ripple(flight_dir: Path) -> float | None:
    f = flight_dir / "internals.csv"
    if not f.is_file():
        return None
    a = load(f)
    if "thrust" not in a or "phase" not in a:
        return None
    keep = (a["phase"] == PHASE_CODE["step"]) | (a["phase"] == PHASE_CODE["hold"])
    t = a["t_tick"][keep] if "t_tick" in a else a["t"][keep]
    return ripple(t, a["thrust"][keep])


def flights(d: Path) -> dict:
    """{case name: flight directory} of a matrix --out directory, or {d.name: d} for one flight."""
    if (d / "internals.csv").is_file():
        return {d.name: d}
    return {p.name: p for p in sorted(d.iterdir()) if (p / "internals.csv").is_file()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dirs", nargs="+", type=Path)
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for d in a.dirs:
        if not d.is_dir():
            p.error(f"{d}: not a directory")
    runs = [flights(d) for d in a.dirs]
    cases = list(dict.fromkeys(c for r in runs for c in r))
    table = {c: [flight_ripple(r[c]) if c in r else None for r in runs] for c in cases}
    fmt = lambda v: "-" if v is None else f"{v:.4f}"     # noqa: E731
    _log.info("| case | " + " | ".join(str(d) for d in a.dirs) + " |")
    _log.info("|---|" + "---:|" * len(a.dirs))
    for c, vals in table.items():
        _log.info(f"| {c} | " + " | ".join(fmt(v) for v in vals) + " |")
    for j, d in enumerate(a.dirs):
        vals = [v[j] for v in table.values() if v[j] is not None]
        lower = sum(1 for v in table.values() if None not in (v[0], v[j]) and v[j] < v[0])
        _log.info(f"{d}: {len(vals)} flights, worst {fmt(max(vals) if vals else None)}"
                  + (f", lower than {a.dirs[0]} on {lower}" if j else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
