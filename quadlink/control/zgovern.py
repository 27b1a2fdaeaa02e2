"""The vertical plan governor (docs/control.md 11.7; `[reference] z_plan_lead_max_m`, `z_plan_lead_max_m_s`):
StepShaper.govern, kept here so reference.py stays the shapers themselves. control/budget.py govern_z calls it
before the vertical shaper's tick."""
from __future__ import annotations

from quadlink.core.ops import SCALAR


def govern(self, z, vz, lead_m, lead_m_s):
    """The plan's lead over the vehicle, bounded (the vertical plan governor; docs/control.md 11.7): while the plan
    moves up (v > 0) r <= z + lead_m and v <= vz + lead_m_s, while it moves down the mirror; at rest, untouched.
    A vehicle that cannot give the planned acceleration (a thrust estimate above the rotors' real limit, drag,
    motor lag) then carries its plan along instead of falling metres behind it: the braking curve is evaluated
    from a state near the vehicle's, so the plan brakes where the vehicle can stop, not where it should have been.
    z, vz: the vehicle's height [m] and vertical speed [m/s]; a lead of 0 (per vehicle too) leaves that bound off."""
    if not self.shaped:
        return
    r, v = self.r, self.v
    if self.ops is SCALAR:
        if v > 0.0:
            if lead_m > 0.0 and r > z + lead_m:
                r = z + lead_m
            if lead_m_s > 0.0 and v > vz + lead_m_s:
                v = vz + lead_m_s if vz + lead_m_s > 0.0 else 0.0
        elif v < 0.0:
            if lead_m > 0.0 and r < z - lead_m:
                r = z - lead_m
            if lead_m_s > 0.0 and v < vz - lead_m_s:
                v = vz - lead_m_s if vz - lead_m_s < 0.0 else 0.0
        self.r, self.v = r, v
        return
    ops = self.ops
    up, down = v > 0.0, v < 0.0
    on_p, on_v = lead_m > 0.0, lead_m_s > 0.0
    r = ops.where(up & on_p, ops.minimum(r, z + lead_m), ops.where(down & on_p, ops.maximum(r, z - lead_m), r))
    v = ops.where(up & on_v, ops.minimum(v, ops.maximum(vz + lead_m_s, 0.0)),
                  ops.where(down & on_v, ops.maximum(v, ops.minimum(vz - lead_m_s, 0.0)), v))
    self.r, self.v = r, v
