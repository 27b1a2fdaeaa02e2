"""One gains change, judged on issue 10's Monte Carlo: settling p95 over the nominal bang-bang bound per axis.

    python bench/gains_scan.py '{"reference.accel_max_z_down_m_s2": 6.0}' [--seeds 42,123] [--base robust]
                               [--runs 1000] [--vary K=F,...] [--wind MEAN,GUST]

Writes the base gains file with the overrides (SECTION.key: value, the keys of quadlink/gains/*.toml) to a temporary
file and runs `quadlink montecarlo --gains FILE` for each seed (the issue's population by default). Prints one line
per change: per seed and axis, settling p95 / bound, overshoot p95 and max [%], and the converged fraction.
docs/history/batch-sessions.md ("R11 sits on a trade-off front") has a table of these.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POPULATION = "mass=0.3,inertia=0.3,motor_tau=0.02,omega_max=0.1"


def write_gains(base: Path, overrides: dict, path: Path) -> None:
    d = tomllib.loads(base.read_text())
    for k, v in overrides.items():
        sec, _, key = k.partition(".")
        if sec not in d or key not in d[sec]:
            raise SystemExit(f"bench/gains_scan.py: unknown gains key {k!r} (SECTION.key of {base.name})")
        d[sec][key] = v
    lines = []
    for sec, kv in d.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in kv.items()]
        lines.append("")
    path.write_text("\n".join(lines))


def montecarlo(gains: Path, seed: int, a, out: Path) -> dict:
    cmd = [sys.executable, "-m", "quadlink", "montecarlo", "--runs", str(a.runs), "--vary", a.vary, "--wind", a.wind,
           "--duration", "10", "--seed", str(seed), "--gains", str(gains), "--out", str(out), "-q"]
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    d = json.loads((out / "summary.json").read_text())
    r = {a_: (d[a_]["settling_time_s"]["p95"] / d["bang_bang_nominal"][a_]["settling_time_s"],
              d[a_]["overshoot_pct"]["p95"], d[a_]["overshoot_pct"]["max"]) for a_ in "xyz"}
    r["converged"] = d["convergence_rate"]
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("overrides", help='JSON object, e.g. \'{"altitude.k_switch_z_m_s2": 8.0}\'')
    ap.add_argument("--seeds", default="42,123")
    ap.add_argument("--base", default="robust", help="bundled gains name or a .toml path (default robust)")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--vary", default=POPULATION)
    ap.add_argument("--wind", default="3,1")
    a = ap.parse_args(argv)
    try:
        over = json.loads(a.overrides)
        seeds = [int(s) for s in a.seeds.split(",")]
    except ValueError as e:
        print(f"bench/gains_scan.py: bad overrides or --seeds: {e}", file=sys.stderr)
        return 2
    base = Path(a.base) if a.base.endswith(".toml") else ROOT / "quadlink" / "gains" / f"{a.base}.toml"
    with tempfile.TemporaryDirectory() as tmp:
        g = Path(tmp) / "gains.toml"
        write_gains(base, over, g)
        cells = [json.dumps(over)]
        for s in seeds:
            r = montecarlo(g, s, a, Path(tmp) / f"mc{s}")
            cells.append(f"seed {s}: " + " ".join(f"{ax} {r[ax][0]:.3f}x/{r[ax][1]:.2f}/{r[ax][2]:.2f}%" for ax in "xyz")
                         + f" converged {r['converged']:.3f}")
    print(" | ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
