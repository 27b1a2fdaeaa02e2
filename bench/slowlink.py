"""The slow link of issue 14 taken apart: real time alone, 50 Hz telemetry alone, +20 ms each way alone, and both
(the matrix's `slow` condition), flown by two real processes over loopback UDP, judged like bench/matrix.py
(testkit/flightmatrix.py: overshoot <= 5 %, settling <= ratio x offline). Nothing is asserted.

    .venv/bin/python bench/slowlink.py --steps "2,0,-2@90" --variants rt,hz50,delay20,slow
    .venv/bin/python bench/slowlink.py --autopilots px4 --outputs rates --variants slow --repeat 3
    .venv/bin/python bench/slowlink.py --vehicle-arg=--physics --vehicle-arg=rotorpy --max-settling-ratio 2

Variants: rt (real time, telemetry at fly's default rate, no relay), hz50 (--telemetry-hz 50), delayD (D ms
added each way by testkit.impair), slow (= hz50 + delay20, the matrix's condition). The load average is printed
with each flight (the machine is shared; real-time figures move with it).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from testkit import flightmatrix as fm  # noqa: E402


def variant_setup(name: str):
    """(telemetry_hz or None, delay_ms or None) of a variant name."""
    if name == "rt":
        return None, None
    if name == "hz50":
        return 50, None
    if name == "slow":
        return 50, 20.0
    if name.startswith("delay"):
        return None, float(name[5:])
    raise ValueError(f"variant must be rt, hz50, delayMS or slow, got {name!r}")


def fly_one(autopilot, output, step, variant, out_dir: Path, vehicle_args=(), fly_args=(), timeout_s=180.0):
    from quadlink import autopilots, outputs
    out_dir.mkdir(parents=True, exist_ok=True)
    hz, delay = variant_setup(variant)
    ned, yaw = fm.parse_step(step)
    py = sys.executable
    port = fm._free_port()
    veh_port = port
    vargv = [py, "-m", "sim_vehicle", "--autopilot", autopilot, "--quiet", *fm.FAST_LAND[autopilot], *vehicle_args]
    fargv = [py, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{port}", "--frame", "ned",
             "--target", *(f"{v:g}" for v in ned), "--hold", "2", *(["--yaw", f"{yaw:g}"] if yaw is not None else []),
             "--output", output, "--out", str(out_dir), *fly_args]
    for name, value in outputs.thrust_setup_params(output, autopilots.by_name(autopilot)):
        fargv += ["--param", f"{name}={value:g}"]
    if hz:
        fargv += ["--telemetry-hz", str(hz)]
    relay = fly = veh = None
    t0 = time.monotonic()
    load0 = os.getloadavg()[0]
    try:
        if delay:
            veh_port = fm._free_port()
            relay = fm._start([py, "-m", "testkit.impair", "--listen", f"127.0.0.1:{veh_port}", "--forward",
                               f"127.0.0.1:{port}", "--delay", f"{delay:g}"])
        vargv += ["--out", f"udpout:127.0.0.1:{veh_port}"]
        with open(out_dir / "fly.stderr", "wb") as ferr:
            fly = fm._start(fargv, stdout=subprocess.DEVNULL, stderr=ferr)
            time.sleep(0.3)
            veh = fm._start(vargv)
            try:
                rc = fly.wait(timeout_s)
            except subprocess.TimeoutExpired:
                rc = None
    finally:
        fm._stop(fly)
        fm._stop(veh)
        fm._stop(relay)
    o = fm.Outcome(fm.Case(autopilot, output, step, variant, tuple(vehicle_args), tuple(fly_args)), rc,
                   wall_s=time.monotonic() - t0)
    try:
        o.metrics = json.loads((out_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        o.metrics = {}
    return o, 0.5 * (load0 + os.getloadavg()[0])


def horizon_p50_s(out_dir: Path):
    """Median prediction horizon (t_tick - t_sample) of the flight's logged ticks [s], or None."""
    import numpy as np
    try:
        z = np.load(out_dir / "internals.npz")
        cols = list(z["columns"])
        return float(np.median(z["log"][:, cols.index("horizon_s")]))
    except (OSError, ValueError, KeyError):
        return None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--autopilots", default="px4,ardupilot")
    p.add_argument("--outputs", default="attitude,rates")
    p.add_argument("--steps", default=";".join(fm.STEPS_NED))
    p.add_argument("--variants", default="slow")
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--vehicle-arg", action="append", default=[])
    p.add_argument("--fly-arg", action="append", default=[])
    p.add_argument("--max-settling-ratio", type=float, default=1.6)
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    out = Path(a.out) if a.out else fm.tmpdir()
    n = n_ok = 0
    print("| case | ok | x os % | x ts/off | y os % | y ts/off | z os % | z ts/off | horizon p50 ms | load | note |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for ap in a.autopilots.split(","):
        for o_name in a.outputs.split(","):
            for step in a.steps.split(";"):
                for var in a.variants.split(","):
                    for k in range(a.repeat):
                        d = out / f"{ap}_{o_name}_{step.replace(',', '_').replace('@', 'y')}_{var}_{k}"
                        o, load = fly_one(ap, o_name, step, var, d, a.vehicle_arg, a.fly_arg)
                        fm.judge(o, max_settling_ratio=a.max_settling_ratio)
                        r = fm.row(o)
                        hz = horizon_p50_s(d)
                        cells = [o.case.name, "yes" if o.ok else "NO"]
                        for ax in "xyz":
                            for key in (f"{ax}_os", f"{ax}_ratio"):
                                v = r.get(key)
                                cells.append("-" if v is None else f"{v:.2f}")
                        cells += ["-" if hz is None else f"{hz * 1e3:.0f}", f"{load:.1f}", "; ".join(o.failures)[:80]]
                        print("| " + " | ".join(cells) + " |", flush=True)
                        n += 1
                        n_ok += o.ok
    print(f"\n{n_ok} of {n} pass", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
