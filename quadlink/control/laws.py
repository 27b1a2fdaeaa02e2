"""The sliding laws of the cascade, one loop at a time: the paper's reaching law and its robust variants.

Every loop of the cascade (roll, pitch, yaw, altitude, x, y) is a double integrator y'' = v + d after the
model's known terms are removed; d is the matched disturbance (mass, thrust-curve, inertia error, wind
drag, motor lag). With e = y_r - y and the paper's surface s = y' - y_r' - alpha e (smc.surface),
s' = v - y_r'' + alpha (s + alpha e) + d. The laws differ in what they make of s' (docs/control.md, "Robust
laws", derivations and stability arguments):

* ``paper``     (eqs 30, 35, 41 corrected)  v = y_r'' - alpha s - alpha^2 e - k_sw sw(s) - k_lin s
                 -> s' = -k_sw sw(s) - k_lin s + d: a constant d leaves s* != 0, so e* = -s*/alpha != 0.
* ``integral``  conditional integrator (Seshagiri & Khalil 2005): S = s + k_i sigma,
                 sigma' = -k_i sigma + Phi sat(S/Phi), and v makes S' = -k_sw sw(S) - k_lin S + d.
                 Inside the layer sigma' = s, so at rest s = 0 and e = 0 exactly; outside it
                 |k_i sigma| <= Phi: the integral cannot wind up (anti-windup by construction).
* ``st``        super-twisting (Levant 1993; Moreno & Osorio 2012), a continuous second-order SMC:
                 v = ... - k_sw sqrt(|s|/Phi) sw(s) - k_lin s + w,  w' = -k_tw sw(s), |w| <= d_max.
                 With sw = sign and |d'| <= L < k_tw, s and s' reach 0 in finite time; w -> -d.
* ``eso``, ``integral-eso``, ``st-eso``: the same laws on the residual after a disturbance estimate
                 (quadlink.control.observer): v_total = v - d_hat, and the thrust-scale estimate divides U1.

All of it is written once against the ops namespace (floats or (N,) arrays with per-vehicle gains), so the
batch engine runs the same lines (batch == scalar, tests/test_laws.py).
"""
from __future__ import annotations

from quadlink.core.ops import SCALAR
from quadlink.control import smc

# law name -> (reaching law, uses the disturbance observer)
LAWS = {
    "paper": ("paper", False),
    "integral": ("integral", False),
    "st": ("st", False),
    "eso": ("paper", True),
    "integral-eso": ("integral", True),
    "st-eso": ("st", True),
}
LAW_NAMES = tuple(LAWS)
LAW_HELP = ("paper (the paper's corrected reaching law, for the reproduction) | integral (conditional "
            "integrator, anti-windup) | st (super-twisting) | eso | integral-eso | st-eso (the same laws on "
            "an extended-state-observer disturbance and thrust-scale estimate)")


def check_law(name) -> str:
    if name not in LAWS:
        raise ValueError(f"law must be one of {', '.join(LAW_NAMES)}, got {name!r}")
    return name


def uses_observer(name: str) -> bool:
    return LAWS[check_law(name)][1]


class SlidingLaw:
    """The reaching law of one loop. ``accel(e, s, ref_accel, alpha, k_sw, k_lin)`` returns
    (v, S, sw(S)): the commanded acceleration, the sliding variable the law switches on (s for paper/st,
    S = s + k_i sigma for integral) and its switching value (for logs and the chattering metric).

    kind      'paper' | 'integral' | 'st'
    sw        the cascade's switching function (smc.switch_function), width phi = boundary layer
    k_i       conditional-integrator rate [1/s]          (integral)
    k_tw      super-twisting integral gain [unit/s^3]    (st)
    d_max     bound on the super-twisting integral |w| [unit/s^2] (anti-windup; st)
    Gains may be floats or (N,) arrays (ops=ARRAY)."""

    def __init__(self, kind: str, sw, phi, dt: float, ops=SCALAR, k_i=0.0, k_tw=0.0, d_max=0.0):
        if kind not in ("paper", "integral", "st"):
            raise ValueError(f"reaching law must be paper, integral or st, got {kind!r}")
        self.kind, self.sw, self.phi, self.dt, self.ops = kind, sw, phi, dt, ops
        self.k_i, self.k_tw, self.d_max = k_i, k_tw, d_max
        self.inv_phi = 1.0 / phi
        self.accel = {"paper": self._paper, "integral": self._integral, "st": self._st}[kind]
        self.reset()

    def reset(self):
        self.sigma = 0.0        # conditional integrator state [unit of s * s]
        self.w = 0.0            # super-twisting integral [unit/s^2]

    def _paper(self, e, s, ref_accel, alpha, k_sw, k_lin):
        sw = self.sw(s)
        return smc.accel_command(e, s, ref_accel, alpha, k_sw, k_lin, sw), s, sw

    def _integral(self, e, s, ref_accel, alpha, k_sw, k_lin):
        k_i, phi = self.k_i, self.phi
        big_s = s + k_i * self.sigma
        sw = self.sw(big_s)
        # sigma' = -k_i sigma + Phi sat(S/Phi): bounded |k_i sigma| <= Phi whatever S does
        sig_dot = -k_i * self.sigma + phi * self.ops.clip(big_s * self.inv_phi, -1.0, 1.0)
        # v makes S' = s' + k_i sigma' = -k_sw sw(S) - k_lin S (+ d)
        v = ref_accel - alpha * s - alpha * alpha * e - k_i * sig_dot - k_sw * sw - k_lin * big_s
        self.sigma = self.sigma + self.dt * sig_dot
        return v, big_s, sw

    def _st(self, e, s, ref_accel, alpha, k_sw, k_lin):
        ops = self.ops
        sw = self.sw(s)
        w = self.w
        v = ref_accel - alpha * s - alpha * alpha * e - k_sw * ops.sqrt(ops.fabs(s) * self.inv_phi) * sw \
            - k_lin * s + w
        d_max = self.d_max
        self.w = ops.clip(w - self.dt * self.k_tw * sw, -d_max, d_max)
        return v, s, sw


def loop_laws(gains, kind: str, sw, dt: float, ops=SCALAR) -> dict:
    """The six loops' SlidingLaw objects: {'roll', 'pitch', 'yaw', 'z', 'x', 'y'} for `kind`."""
    g = gains
    phi = g.boundary_layer
    att = dict(k_i=g.k_integral_att_1_s, k_tw=g.k_twist_att_rad_s3, d_max=g.disturbance_max_att_rad_s2)
    z = dict(k_i=g.k_integral_z_1_s, k_tw=g.k_twist_z_m_s3, d_max=g.disturbance_max_z_m_s2)
    xy = dict(k_i=g.k_integral_xy_1_s, k_tw=g.k_twist_xy_m_s3, d_max=g.disturbance_max_xy_m_s2)
    return {"roll": SlidingLaw(kind, sw, phi, dt, ops, **att), "pitch": SlidingLaw(kind, sw, phi, dt, ops, **att),
            "yaw": SlidingLaw(kind, sw, phi, dt, ops, **att), "z": SlidingLaw(kind, sw, phi, dt, ops, **z),
            "x": SlidingLaw(kind, sw, phi, dt, ops, **xy), "y": SlidingLaw(kind, sw, phi, dt, ops, **xy)}
