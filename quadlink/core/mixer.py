"""Mixer: (U1..U4) -> rotor speeds, the inverse of eqs (19)-(20), saturated to [0, w_max].

Squared rotor speeds W_i = w_i^2 [(rad/s)^2] solve
    U1 = b(W1+W2+W3+W4), U2 = b l (W4-W2), U3 = b l (W3-W1), U4 = d (W1+W3-W2-W4)      (19), (20)
exactly:
    W1 = U1/4b - U3/2bl + U4/4d      W2 = U1/4b - U2/2bl - U4/4d
    W3 = U1/4b + U3/2bl + U4/4d      W4 = U1/4b + U2/2bl - U4/4d
Modes:
  "clip"               each W_i clipped to [0, w_max^2] on its own (torques distort when thrust saturates);
  "attitude_priority"  priorities roll/pitch > thrust > yaw (as PX4's mixer): the roll/pitch differential is
                       kept (scaled down together, direction kept, only if even it does not fit), the collective
                       is moved as little as needed to make room for it, and the yaw differential gets what
                       room is left at that collective. Yaw authority is the cheapest to give up: its torque
                       is small (d/bl ~ 0.1 of roll/pitch per unit W) and a yaw error does not move the vehicle.
Works on floats (ops=SCALAR) and arrays (ops=ARRAY).
"""
from math import sqrt

from quadlink.core.model import Coefficients
from quadlink.core.ops import SCALAR

MODES = ("attitude_priority", "clip")


def mix(u1, u2, u3, u4, c: Coefficients, mode: str = "attitude_priority", ops=SCALAR):
    """Return rotor speeds (w1, w2, w3, w4) [rad/s] for thrust u1 [N] and torques u2..u4 [N m]."""
    if ops is SCALAR and mode == "attitude_priority":
        return _priority_float(u1, u2, u3, u4, c)
    b, bl2, d4 = c.thrust_coeff_N_s2, 2.0 * c.thrust_coeff_N_s2 * c.arm_length_m, 4.0 * c.drag_coeff_N_m_s2
    wmax2 = c.omega_max_rad_s * c.omega_max_rad_s
    base = u1 / (4.0 * b)
    yaw = u4 / d4
    d1, d2, d3, d4_ = -u3 / bl2 + yaw, -u2 / bl2 - yaw, u3 / bl2 + yaw, u2 / bl2 - yaw
    if mode == "attitude_priority":
        hi, lo, cl = ops.maximum, ops.minimum, ops.clip
        a, bb = u3 / bl2, u2 / bl2                       # roll/pitch halves: W1 -= a, W3 += a, W2 -= bb, W4 += bb
        fa, fb = ops.fabs(a), ops.fabs(bb)
        half = hi(fa, fb)                                # the roll/pitch spread is 2 * half
        # 1. roll/pitch first: scaled down together (direction kept) only if even they do not fit
        sc = ops.where(2.0 * half > wmax2, wmax2 / hi(2.0 * half, 1e-300), 1.0)
        a, bb, fa, fb = a * sc, bb * sc, fa * sc, fb * sc
        # the rotor pair that yaw raises (1, 3 for yaw > 0) has half-width gp, the pair it lowers gn
        pos = yaw >= 0.0
        gp, gn = ops.where(pos, fa, fb), ops.where(pos, fb, fa)
        ay = ops.fabs(yaw)
        # 2. thrust next: the collectives for which some yaw Y in [0, |yaw|] fits,
        #    base + Y in [gp, M - gp] and base - Y in [gn, M - gn], form [lo_b, hi_b]
        y_lo = cl(0.5 * (gp - gn), 0.0, ay)
        y_hi = cl(0.5 * (gn - gp), 0.0, ay)
        lo_b = hi(gp - y_lo, gn + y_lo)
        hi_b = lo(wmax2 - gp - y_hi, wmax2 - gn + y_hi)
        base = cl(base, lo_b, hi_b)
        # 3. yaw last: the largest |Y| <= |yaw| that fits at that collective
        ay = hi(lo(lo(wmax2 - gp - base, base - gn), ay), 0.0)
        yaw = ops.where(pos, ay, -ay)
        d1, d2, d3, d4_ = -a + yaw, -bb - yaw, a + yaw, bb - yaw
    elif mode != "clip":
        raise ValueError(f"mixer mode must be one of {', '.join(MODES)}, got {mode!r}")
    cl = ops.clip
    return (ops.sqrt(cl(base + d1, 0.0, wmax2)), ops.sqrt(cl(base + d2, 0.0, wmax2)),
            ops.sqrt(cl(base + d3, 0.0, wmax2)), ops.sqrt(cl(base + d4_, 0.0, wmax2)))


def _priority_float(u1, u2, u3, u4, c: Coefficients):
    """mix(..., "attitude_priority") on floats: the same operations in the same order as the ops path
    above (bit-identical; tests/test_model_mixer.py), without the ops-namespace calls (one vehicle's hot loop)."""
    b, bl2, d4 = c.thrust_coeff_N_s2, 2.0 * c.thrust_coeff_N_s2 * c.arm_length_m, 4.0 * c.drag_coeff_N_m_s2
    wmax2 = c.omega_max_rad_s * c.omega_max_rad_s
    base = u1 / (4.0 * b)
    yaw = u4 / d4
    a, bb = u3 / bl2, u2 / bl2
    fa, fb = abs(a), abs(bb)
    half = fa if fa >= fb else fb
    if 2.0 * half > wmax2:
        sc = wmax2 / max(2.0 * half, 1e-300)
        a, bb, fa, fb = a * sc, bb * sc, fa * sc, fb * sc
    pos = yaw >= 0.0
    gp, gn = (fa, fb) if pos else (fb, fa)
    ay = abs(yaw)
    y_lo = 0.5 * (gp - gn)
    y_lo = 0.0 if y_lo < 0.0 else ay if y_lo > ay else y_lo
    y_hi = 0.5 * (gn - gp)
    y_hi = 0.0 if y_hi < 0.0 else ay if y_hi > ay else y_hi
    lo_b = max(gp - y_lo, gn + y_lo)
    hi_b = min(wmax2 - gp - y_hi, wmax2 - gn + y_hi)
    base = lo_b if base < lo_b else hi_b if base > hi_b else base
    ay = max(min(min(wmax2 - gp - base, base - gn), ay), 0.0)
    yaw = ay if pos else -ay
    out = []
    for d in (-a + yaw, -bb - yaw, a + yaw, bb - yaw):
        v = base + d
        out.append(sqrt(0.0 if v < 0.0 else wmax2 if v > wmax2 else v))
    return tuple(out)
