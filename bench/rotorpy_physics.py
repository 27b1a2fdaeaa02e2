"""Cost of a physics step: the paper plant vs RotorPy (`sim-vehicle --physics rotorpy`), side by side in one run.

    python bench/rotorpy_physics.py [--seconds S] [--vehicle NAME] [--repeat K] [--rotorpy-hz HZ]

Each plant flies S simulated seconds of hover from the air (paper at 1 kHz, RotorPy at --rotorpy-hz, default 1 kHz) (paper: rotor speeds held; RotorPy: a level
ThrustAttitude at the weight through its attitude controller), best of K runs; prints wall microseconds per
step, the real-time factor (simulated / wall seconds) and the RotorPy / paper ratio. Figures only, never
asserted (machines and load differ); real-time use of --physics rotorpy needs a real-time factor > 1.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadlink.control.protocol import ThrustAttitude  # noqa: E402
from quadlink.core.model import hover_state  # noqa: E402
from sim_vehicle import backend  # noqa: E402
from sim_vehicle.vehicle import Config  # noqa: E402


def _plant(physics: str, vehicle: str, rotorpy_hz: float):
    cfg = Config(physics=physics, rotorpy_vehicle=vehicle, rotorpy_hz=rotorpy_hz)
    af = backend.default_airframe(cfg)
    ph = backend.make_physics(cfg, af, 1.0 / backend.physics_hz(cfg))
    x = hover_state(5.0, 0.0, 0.0, 0.3)
    if physics == "rotorpy":
        ph.set_state(x, (af.omega_hover_rad_s,) * 4)
        cmd = ThrustAttitude(af.weight_N, (0.0, 0.0, 0.3))
    else:
        ph.x = x
        ph.on_ground = ph.landed = False
        cmd = (af.omega_hover_rad_s,) * 4
    return ph, cmd


def _run(physics: str, vehicle: str, seconds: float, rotorpy_hz: float) -> float:
    """Wall seconds per simulated second."""
    ph, cmd = _plant(physics, vehicle, rotorpy_hz)
    n = int(round(seconds / ph.step_s))
    t0 = time.perf_counter()
    for _ in range(n):
        ph.set_rotor_command(cmd)
        ph.step()
    return (time.perf_counter() - t0) / (n * ph.step_s)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per run (default 2)")
    ap.add_argument("--vehicle", default="hummingbird", help="RotorPy vehicle (default hummingbird)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per plant, best kept (default 3)")
    ap.add_argument("--rotorpy-hz", type=float, default=1000.0, help="RotorPy's step rate (default 1000)")
    a = ap.parse_args()
    best = {}
    for _ in range(a.repeat):                       # interleaved, so both see the same machine load
        for physics in backend.BACKENDS:
            s = _run(physics, a.vehicle, a.seconds, a.rotorpy_hz)
            best[physics] = min(best.get(physics, s), s)
    hz = {"paper": 1000.0, "rotorpy": a.rotorpy_hz}
    for physics, s in best.items():
        print(f"{physics:8s} {hz[physics]:6.0f} Hz  {s / hz[physics] * 1e6:8.1f} us/step   "
              f"real-time factor {1.0 / s:6.2f}x")
    print(f"rotorpy / paper: {best['rotorpy'] / best['paper']:.1f}x the cost per simulated second ({a.vehicle})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
