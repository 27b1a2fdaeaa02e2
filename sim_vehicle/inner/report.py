"""Step responses of the inner loops on the plant: `python -m sim_vehicle.inner.report` (docs/sim_vehicle.md).

For each personality, with the autopilot's shipped defaults and with the airframe's values
(sim_vehicle.inner.params.AIRFRAME_VALUES): a 10 deg roll step and a 30 deg yaw step from hover at the hover
thrust, setpoints at 250 Hz, physics at 1 kHz; printed: time to 63 % and 90 % and the overshoot.
"""
from __future__ import annotations

import math
import sys

from quadlink.control.protocol import ThrustAttitude
from quadlink.core.model import PHI, PSI, hover_state
from quadlink.core.params import load_airframe

from sim_vehicle.inner import InnerLoop, airframe_values, param_rows
from sim_vehicle.physics import Physics


def values(airframe_name: str | None, **over) -> dict:
    """Shipped defaults, plus the airframe's values if airframe_name is given, plus `over`."""
    vals = {r[0]: float(r[4]) for r in param_rows(None)}
    if airframe_name:
        vals.update(airframe_values(airframe_name))
    vals.update(over)
    return vals


def step_response(autopilot: str, axis: int, step_rad: float, vals: dict, seconds: float = 3.0):
    """(t63, t90, overshoot %) of an attitude step about paper axis index PHI or PSI, from hover at 5 m."""
    af = load_airframe()
    ph = Physics(af, 0.001)
    loop = InnerLoop(autopilot, 0.001)
    loop.configure(vals.__getitem__, af)
    ph.attach_inner(loop)
    ph.x = hover_state(5.0)
    ph.on_ground = ph.landed = False
    ph.w = [af.omega_hover_rad_s] * 4
    att = [0.0, 0.0, 0.0]
    att[0 if axis == PHI else 2] = step_rad
    cmd = ThrustAttitude(loop.hover * loop.thrust_max_N, tuple(att))
    t63 = t90 = math.inf
    peak = 0.0
    for k in range(int(seconds * 1000)):
        if k % 4 == 0:
            ph.set_rotor_command(cmd)
        ph.step()
        v, t = ph.x[axis], (k + 1) * 1e-3
        peak = max(peak, v)
        if t63 == math.inf and v >= 0.632 * step_rad:
            t63 = t
        if t90 == math.inf and v >= 0.9 * step_rad:
            t90 = t
    return t63, t90, 100.0 * (peak / step_rad - 1.0)


def main() -> None:
    out = sys.stdout.write
    out("| personality | gains | 10 deg roll: t63 / t90 / overshoot | 30 deg yaw: t63 / t90 / overshoot |\n")
    out("|---|---|---|---|\n")
    for ap in ("px4", "ardupilot"):
        for label, vals in (("shipped defaults", values(None, thr_mdl_fac=0.5)), ("OS4 airframe values", values("OS4"))):
            r = step_response(ap, PHI, math.radians(10.0), vals)
            y = step_response(ap, PSI, math.radians(30.0), vals, 5.0)
            out(f"| {ap} | {label} | {r[0]:.3f} s / {r[1]:.3f} s / {max(r[2], 0.0):.1f} % "
                f"| {y[0]:.3f} s / {y[1]:.3f} s / {max(y[2], 0.0):.1f} % |\n")


if __name__ == "__main__":
    main()
