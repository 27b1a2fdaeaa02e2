"""Issue 10's side-by-side table: every sliding law on one gains file, and the PID baseline, on the nominal step and
the issue's Monte Carlo, printed as the two markdown tables of docs/control.md 11.4 / docs/batch.md.

    python bench/laws_table.py [--gains robust] [--laws paper,eso,...] [--seeds 42] [--runs 1000]
                               [--target 10 10 10] [--no-mc]

Nominal: `quadlink simulate --gains G --law L` (20 s, scalar loop) -- settling / the bang-bang bound per axis,
overshoot, sign flips/s of s2, s4, s6, s8, s_x, s_y and RMS dU1/dt, dU2/dt; the first row is the paper law with the
paper gains (the reproduction), the last the PID (`--controller pid`, PX4 defaults). Monte Carlo: `quadlink
montecarlo --runs N --vary mass=0.3,inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 3,1 --duration 10 --seed S
--gains G --law L` (the same rows): converged, diverged, overshoot p95 / max, settling p95 / the *nominal* bound
(runs that never settle: count), mean flips/s. Runs the CLI in subprocesses, so the numbers are the CLI's.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAWS = ("paper", "eso", "integral-eso", "st-eso", "integral", "st")
POPULATION = "mass=0.3,inertia=0.3,motor_tau=0.02,omega_max=0.1"
FLIPS = ("s2_roll", "s4_pitch", "s6_yaw", "s8_z", "s_x", "s_y")


def _quadlink(args: list) -> None:
    subprocess.run([sys.executable, "-m", "quadlink", *args, "-q"], check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _rows(gains: str, laws) -> list:
    """(label, extra CLI args) per row: paper gains, each law on `gains`, the PID."""
    rows = [("paper law, paper gains", ["--gains", "paper"])]
    rows += [(f"{law}, {gains}", ["--gains", gains, "--law", law]) for law in laws]
    return rows + [("PID baseline (`--controller pid`, PX4 defaults)", ["--controller", "pid"])]


def nominal(label: str, extra: list, target, out: Path) -> str:
    _quadlink(["simulate", *extra, "--target", *map(str, target), "--no-plots", "--out", str(out)])
    d = json.loads((out / "metrics.json").read_text())
    c = d["controllers"][d["controller"]] if "controllers" in d else d
    bnd = d.get("bang_bang", {})
    ts = []
    for a in "xyz":
        t = c[a]["settling_time_s"]
        b = (bnd.get(a) or {}).get("settling_time_s")
        ts.append("never" if t is None else (f"{t:.2f} ({t / b:.3f}x)" if b else f"{t:.2f}"))
    os_ = " / ".join(f"{c[a]['overshoot_pct']:.2f}" for a in "xyz")
    ch = d.get("chattering")
    if ch and d["controller"] != "pid":
        fl = " / ".join(f"{ch['sign_flips_per_s'][k]:.1f}" for k in FLIPS)
        rms = f"{ch['rms_dU_dt']['U1']:.2f} / {ch['rms_dU_dt']['U2']:.2f}"
    else:
        fl, rms = "(no sliding variables)", ""
    return f"| {label} | {' / '.join(ts)} | {os_} | {fl} | {rms} |"


def montecarlo(label: str, extra: list, seed: int, runs: int, out: Path) -> str:
    _quadlink(["montecarlo", "--runs", str(runs), "--vary", POPULATION, "--wind", "3,1", "--duration", "10",
               "--seed", str(seed), *extra, "--out", str(out)])
    d = json.loads((out / "summary.json").read_text())
    bb = d["bang_bang_nominal"]
    p95 = []
    for a in "xyz":
        st = d[a]["settling_time_s"]
        never = st.get("missing", 0) or 0
        p95.append(f"{st['p95'] / bb[a]['settling_time_s']:.3f}x" + (f" ({never} never)" if never else ""))
    osp = " / ".join(f"{d[a]['overshoot_pct']['p95']:.2f}" for a in "xyz")
    osm = " / ".join(f"{d[a]['overshoot_pct']['max']:.2f}" for a in "xyz")
    fl = d.get("chattering", {}).get("sign_flips_per_s")
    fls = " / ".join(f"{fl[k]['mean']:.1f}" for k in FLIPS) if fl and "pid" not in extra else "--"
    return (f"| {label} (seed {seed}) | {100 * d['convergence_rate']:.1f} % | {d.get('diverged', 0)} | {osp} | {osm} | "
            f"{' / '.join(p95)} | {fls} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default="robust")
    ap.add_argument("--laws", default=",".join(LAWS))
    ap.add_argument("--seeds", default="42")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--target", nargs=3, type=float, default=(10.0, 10.0, 10.0))
    ap.add_argument("--no-mc", action="store_true", help="the nominal table only")
    a = ap.parse_args(argv)
    laws = [s for s in a.laws.split(",") if s]
    bad = [s for s in laws if s not in LAWS]
    if bad:
        ap.error(f"--laws: unknown {bad} (choose from {', '.join(LAWS)})")
    try:
        seeds = [int(s) for s in a.seeds.split(",")]
    except ValueError as e:
        ap.error(f"--seeds: {e}")
    rows = _rows(a.gains, laws)
    with tempfile.TemporaryDirectory() as tmp:
        print(f"Nominal step {tuple(a.target)}: settling [s] (/ bang-bang bound) x / y / z, overshoot x / y / z [%], "
              "flips/s s2/s4/s6/s8/sx/sy, RMS dU1/dt [N/s] / dU2/dt [N m/s]")
        print("| controller | settling x / y / z | overshoot x / y / z [%] | flips/s | RMS dU1, dU2 |\n|---|---|---|---|---|")
        for k, (label, extra) in enumerate(rows):
            print(nominal(label, extra, a.target, Path(tmp) / f"sim{k}"), flush=True)
        if a.no_mc:
            return 0
        print(f"\nMonte Carlo ({a.runs} runs, --vary {POPULATION} --wind 3,1 --duration 10)")
        print("| controller | converged | diverged | overshoot p95 x/y/z [%] | overshoot max x/y/z [%] | settling p95 / "
              "nominal bound x/y/z | flips/s (mean) |\n|---|---:|---:|---|---|---|---|")
        for s in seeds:
            for k, (label, extra) in enumerate(rows):
                print(montecarlo(label, extra, s, a.runs, Path(tmp) / f"mc{s}_{k}"), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
