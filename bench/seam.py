"""What the controller seam costs the float fast path: quadlink simulate's loop (quadlink.sim.loop.run: a
VehicleState per tick, Controller.update -> BodyWrench, the Monitor, internals_values()) against the same
physics, SMC and mixer driven directly through the cascade's stage methods (start/step on the model's list,
inline divergence test, the pre-seam closedloop.py loop), side by side in one run, best of --repeat each.

    python bench/seam.py [--duration 20] [--repeat 5] [--controller smc|pid]

Speed is printed, never asserted (docs/control.md, "The controller protocol").
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from quadlink.control import make_controller  # noqa: E402
from quadlink.core.mixer import mix  # noqa: E402
from quadlink.core.model import coefficients, hover_state, rk4_steps  # noqa: E402
from quadlink.core.params import load_airframe, load_gains  # noqa: E402
from quadlink.sim.closedloop import simulate  # noqa: E402


def direct(af, g, duration_s, rate_hz=250.0, physics_hz=1000.0):
    """The pre-seam loop and log: stage methods on the 12-list, no state or command objects."""
    c = coefficients(af)
    ctl = make_controller("smc", af, g, rate_hz, coeffs=c)
    x = hover_state()
    ctl.start(x, (10.0, 10.0, 10.0), 0.0)
    n_sub = int(round(physics_hz / rate_hz))
    h = 1.0 / physics_hz
    err_max2 = (3.0 * math.sqrt(300.0) + 10.0) ** 2
    w = [af.omega_hover_rad_s] * 4
    log_x, log_w, log_s, log_e, log_att, log_pr = [], [], [], [], [], []
    half_pi = 0.5 * math.pi
    for i in range(int(round(duration_s * rate_hz)) + 1):
        om = w[1] + w[3] - w[0] - w[2]
        u = ctl.step(x, om)
        wc = mix(u[0], u[1], u[2], u[3], c)
        log_x.append(x)
        log_w.append(wc)
        log_s.append(ctl.s)
        log_e.append(ctl.e)
        log_att.append(ctl.attitude_ref)
        log_pr.append(ctl.position_ref)
        ex, ey, ez = x[8] - 10.0, x[10] - 10.0, x[6] - 10.0
        if not (abs(x[0]) <= half_pi and abs(x[2]) <= half_pi and ex * ex + ey * ey + ez * ez <= err_max2):
            break
        w = wc
        x = rk4_steps(0.0, x, w, c, h, n_sub)
    m = len(log_x)                                  # the log, as the pre-seam closedloop.py built it
    wl = np.array(log_w, dtype=float).reshape(m, 4)
    sq = wl * wl
    bl = c.thrust_coeff_N_s2 * c.arm_length_m
    u_log = np.column_stack([c.thrust_coeff_N_s2 * sq.sum(axis=1), bl * (sq[:, 3] - sq[:, 1]),
                             bl * (sq[:, 2] - sq[:, 0]), c.drag_coeff_N_m_s2 * (sq[:, 0] + sq[:, 2] - sq[:, 1] - sq[:, 3])])
    pr = np.array(log_pr, dtype=float).reshape(m, 9)
    return np.column_stack([np.arange(m) / rate_hz, np.array(log_x, dtype=float).reshape(m, 12), u_log, wl,
                            np.array(log_s, dtype=float).reshape(m, 6), np.array(log_e, dtype=float).reshape(m, 6),
                            np.array(log_att, dtype=float).reshape(m, 3), pr[:, 0], pr[:, 3], pr[:, 6]])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, metavar="S")
    ap.add_argument("--repeat", type=int, default=5, metavar="K")
    a = ap.parse_args(argv)
    if not (a.duration > 0 and a.repeat >= 1):
        print("bench/seam.py: --duration must be > 0 and --repeat >= 1", file=sys.stderr)
        return 2
    af, g = load_airframe(), load_gains()
    simulate(af, g, (10.0, 10.0, 10.0), 1.0)                 # warm-up
    best = {"seam (quadlink.sim.loop.run)": math.inf, "direct (stage methods)": math.inf, "pid (seam)": math.inf}
    for _ in range(a.repeat):                                # interleaved, so load changes hit both alike
        for name in best:
            t0 = time.process_time()
            if name.startswith("seam"):
                simulate(af, g, (10.0, 10.0, 10.0), a.duration)
            elif name.startswith("pid"):
                simulate(af, None, (10.0, 10.0, 10.0), a.duration, controller="pid")
            else:
                direct(af, g, a.duration)
            best[name] = min(best[name], time.process_time() - t0)
    print(f"bench/seam.py: {a.duration:g} s simulated (RK4 1 kHz, controller 250 Hz), CPU seconds, best of {a.repeat}")
    for name, s in best.items():
        print(f"  {name:30s} {s:7.3f} s CPU  {a.duration / s:6.1f}x real time (CPU)")
    ratio = best["seam (quadlink.sim.loop.run)"] / best["direct (stage methods)"]
    print(f"seam / direct: {ratio:.3f} (the seam's cost per tick: "
          f"{(best['seam (quadlink.sim.loop.run)'] - best['direct (stage methods)']) / (a.duration * 250) * 1e6:.1f} us)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
