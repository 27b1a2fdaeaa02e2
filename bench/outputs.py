"""What the output registry and the autopilot profiles cost: per setpoint, the client's encode (Command ->
message, quadlink.outputs) and the vehicle's decode (message -> Command), against the 4 ms control period of a
250 Hz loop; and the start-up cost of loading the profiles (pymavlink.mavutil, the source of the mode tables),
against loading the link layer alone, each in a fresh interpreter.

    .venv/bin/python bench/outputs.py [--n 20000]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadlink import autopilots, outputs  # noqa: E402
from quadlink.control.protocol import BodyWrench, ThrustAttitude, ThrustRates  # noqa: E402
from quadlink.core.params import load_airframe  # noqa: E402
from quadlink.link import mavlink as ml  # noqa: E402

PERIOD_US = 4000.0
COMMANDS = {"attitude": ThrustAttitude(6.0, (0.1, -0.05, 0.3)), "rates": ThrustRates(6.0, (0.4, -0.2, 0.1)),
            "actuator": BodyWrench(6.0, (0.01, -0.02, 0.003))}


def _per_call_us(fn, n: int) -> float:
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def _import_s(stmt: str) -> float:
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", stmt], check=True, cwd=Path(__file__).resolve().parents[1])
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="calls per measurement (best of 3)")
    args = ap.parse_args()
    af = load_airframe()
    mav = ml.MAVLink(None, 245, 191)
    px4 = autopilots.by_name("px4")
    print(f"outputs bench: best of 3 x {args.n} calls; fraction of a {PERIOD_US:g} us control period")
    for name, cmd in COMMANDS.items():
        enc = outputs.Encoder(name, mav, 1, 1, af, af.thrust_max_N)
        msg = enc.fill(1, cmd)
        wire = mav.decode(bytearray(msg.pack(mav)))
        e_us = _per_call_us(lambda e=enc, c=cmd: e.fill(1, c), args.n)
        p_us = _per_call_us(lambda m=msg: m.pack(mav), args.n)
        d_us = _per_call_us(lambda w=wire: outputs.decode_setpoint(w, af, px4), args.n)
        print(f"  {name:8s} encode {e_us:6.2f} us ({e_us / PERIOD_US:.2%})  pack {p_us:6.2f} us  "
              f"vehicle decode {d_us:6.2f} us ({d_us / PERIOD_US:.2%})  encode/pack = {e_us / p_us:.2f}")
    link_s = _import_s("import quadlink.link")
    prof_s = _import_s("import quadlink.link, quadlink.autopilots")
    print(f"  start-up: import quadlink.link {link_s * 1e3:.0f} ms, + quadlink.autopilots {prof_s * 1e3:.0f} ms "
          f"(ratio {prof_s / link_s:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
