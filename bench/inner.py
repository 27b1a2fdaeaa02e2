"""What the autopilot inner loops cost per physics step, measured side by side in one run (printed, never asserted).

    .venv/bin/python bench/inner.py [--steps N]

A paper-plant Physics step (RK4, 1 kHz) without an inner loop, and with the PX4 / ArduPilot inner loop attached
(tracking a small attitude offset from hover; the controllers run every second step, the motors every step).
Interleaved repeats, best of each, printed as ratios to the plain step.
"""
from __future__ import annotations

import argparse
import time

from quadlink.control.protocol import ThrustAttitude
from quadlink.core.model import hover_state
from quadlink.core.params import load_airframe

from sim_vehicle.inner import InnerLoop
from sim_vehicle.inner.report import values
from sim_vehicle.physics import Physics


def _physics(autopilot):
    af = load_airframe()
    ph = Physics(af, 0.001)
    ph.x = hover_state(5.0)
    ph.on_ground = ph.landed = False
    ph.w = [af.omega_hover_rad_s] * 4
    if autopilot is None:
        ph.set_rotor_command(ph.w)
        return ph
    loop = InnerLoop(autopilot, 0.001)
    loop.configure(values(af.name).__getitem__, af)
    ph.attach_inner(loop)
    ph.set_rotor_command(ThrustAttitude(loop.hover * loop.thrust_max_N, (0.05, 0.0, 0.1)))
    return ph


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    args = ap.parse_args(argv)
    best: dict = {}
    for _ in range(5):
        for name in (None, "px4", "ardupilot"):
            ph = _physics(name)
            t = time.perf_counter()
            for _ in range(args.steps):
                ph.step()
            dt = (time.perf_counter() - t) / args.steps
            best[name] = min(best.get(name, dt), dt)
    print(f"plain physics step: {best[None] * 1e6:.1f} us")
    for name in ("px4", "ardupilot"):
        print(f"with the {name} inner loop: {best[name] * 1e6:.1f} us = {best[name] / best[None]:.2f}x the plain step")


if __name__ == "__main__":
    main()
