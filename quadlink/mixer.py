"""Mixer: (U1..U4) -> rotor speeds, the inverse of eqs (19)-(20), saturated to [0, w_max].

Squared rotor speeds W_i = w_i^2 [(rad/s)^2] solve
    U1 = b(W1+W2+W3+W4), U2 = b l (W4-W2), U3 = b l (W3-W1), U4 = d (W1+W3-W2-W4)      (19), (20)
exactly:
    W1 = U1/4b - U3/2bl + U4/4d      W2 = U1/4b - U2/2bl - U4/4d
    W3 = U1/4b + U3/2bl + U4/4d      W4 = U1/4b + U2/2bl - U4/4d
Modes:
  "clip"               each W_i clipped to [0, w_max^2] on its own (torques distort when thrust saturates);
  "attitude_priority"  the collective part is moved so the torque part fits in [0, w_max^2]; if even the
                       torque spread does not fit, the torques are scaled down together (direction kept).
Works on floats (ops=SCALAR) and arrays (ops=ARRAY).
"""
from .model import Coefficients
from .ops import SCALAR

MODES = ("attitude_priority", "clip")


def mix(u1, u2, u3, u4, c: Coefficients, mode: str = "attitude_priority", ops=SCALAR):
    """Return rotor speeds (w1, w2, w3, w4) [rad/s] for thrust u1 [N] and torques u2..u4 [N m]."""
    b, bl2, d4 = c.thrust_coeff_N_s2, 2.0 * c.thrust_coeff_N_s2 * c.arm_length_m, 4.0 * c.drag_coeff_N_m_s2
    wmax2 = c.omega_max_rad_s * c.omega_max_rad_s
    base = u1 / (4.0 * b)
    yaw = u4 / d4
    d1, d2, d3, d4_ = -u3 / bl2 + yaw, -u2 / bl2 - yaw, u3 / bl2 + yaw, u2 / bl2 - yaw
    if mode == "attitude_priority":
        hi, lo = ops.maximum, ops.minimum
        dmax = hi(hi(d1, d2), hi(d3, d4_))
        dmin = lo(lo(d1, d2), lo(d3, d4_))
        spread = dmax - dmin
        scale = ops.where(spread > wmax2, wmax2 / ops.maximum(spread, 1e-300), 1.0)
        d1, d2, d3, d4_, dmax, dmin = d1 * scale, d2 * scale, d3 * scale, d4_ * scale, dmax * scale, dmin * scale
        base = ops.clip(base, -dmin, wmax2 - dmax)
    elif mode != "clip":
        raise ValueError(f"mixer mode must be one of {', '.join(MODES)}, got {mode!r}")
    cl = ops.clip
    return (ops.sqrt(cl(base + d1, 0.0, wmax2)), ops.sqrt(cl(base + d2, 0.0, wmax2)),
            ops.sqrt(cl(base + d3, 0.0, wmax2)), ops.sqrt(cl(base + d4_, 0.0, wmax2)))
