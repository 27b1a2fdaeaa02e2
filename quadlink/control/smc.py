"""The paper's backstepping sliding-mode laws, eqs (22)-(41), corrected (docs/control.md, errata E15-E20).

Every axis has the same two-step backstepping structure. For an angle or a position with error
    e = ref - actual                                  eqs (22), (31), (33), (36)
the sliding surface is
    s = rate - ref_dot - alpha e                      eqs (27), (32), (34), (38) with E15 (dot on ref)
                                                      and E18 (minus sign on alpha e in (37)/(38))
and the proportional-rate reaching law  s_dot = -k_sw sw(s) - k_lin s  (eqs 29, 40) is solved for
the input. Since e_dot = ref_dot - rate = -(s + alpha e),
    s_dot = accel - ref_ddot + alpha (s + alpha e)
so the commanded acceleration is
    accel = ref_ddot - alpha s - alpha^2 e - k_sw sw(s) - k_lin s          (corrected 30, 35, 41; E16, E17, E19)
The attitude laws then remove the Coriolis / gyroscopic terms and divide by b_i; the altitude law adds
g and divides by cos(phi) cos(theta). Everything works on floats and arrays (ops namespace).

The Lyapunov function V = (e^2 + s^2)/2 (eqs 23, 28, 39) then has
    V_dot = -alpha e^2 - e s - k_sw s sw(s) - k_lin s^2,  negative definite iff 4 alpha k_lin > 1  (E20).

The paper's laws *as printed* are kept in `accel_as_printed` and `surface_as_printed` so that the
documentation and tests can show what they do.
"""
from __future__ import annotations

from quadlink.core.ops import SCALAR

SWITCH_FUNCTIONS = ("sign", "sat", "tanh")


def switch(s, kind: str, width, ops=SCALAR):
    """Switching function: sign (the paper), sat(s/width) boundary layer, or tanh(s/width)."""
    if kind == "sign":
        return ops.sign(s)
    if kind == "sat":
        return ops.clip(s / width, -1.0, 1.0)
    if kind == "tanh":
        return ops.tanh(s / width)
    raise ValueError(f"switching function must be one of {', '.join(SWITCH_FUNCTIONS)}, got {kind!r}")


def switch_function(kind: str, width, ops=SCALAR):
    """The switching function as a one-argument callable (cheaper per tick than switch(); same values)."""
    if kind not in SWITCH_FUNCTIONS:
        raise ValueError(f"switching function must be one of {', '.join(SWITCH_FUNCTIONS)}, got {kind!r}")
    if ops is SCALAR:
        if kind == "sign":
            return lambda s: 1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0 * s
        # s / width exactly as switch() computes it, so the float and array paths agree to the last bit
        if kind == "sat":
            return lambda s: -1.0 if s / width < -1.0 else 1.0 if s / width > 1.0 else s / width
        tanh = ops.tanh
        return lambda s: tanh(s / width)
    return lambda s: switch(s, kind, width, ops)


def surface(e, rate, ref_rate, alpha):
    """Sliding variable s = rate - ref_rate - alpha*e: eqs (27), (32), (34), (38) corrected (E15, E18)."""
    return rate - ref_rate - alpha * e


def accel_command(e, s, ref_accel, alpha, k_sw, k_lin, sw):
    """Acceleration that makes s_dot = -k_sw sw - k_lin s (corrected 30/35/41; E16, E17, E19).

    sw is switch(s, ...) evaluated by the caller (so the caller can log it)."""
    return ref_accel - alpha * s - alpha * alpha * e - k_sw * sw - k_lin * s


# --- as printed in the paper (for the docs and the divergence tests) -------------------------------
def surface_as_printed_altitude(e, rate, ref_rate, alpha):
    """eqs (37)/(38) as printed: s8 = x8 - x7d_dot + alpha7 z7 (an unstable surface, errata E18)."""
    return rate - ref_rate + alpha * e


def accel_as_printed_attitude(e, s, alpha, k_sw, k_lin, sw):
    """eqs (30)/(35) as printed: drops -alpha*s and ref_ddot (errata E17): closed loop s_dot=(alpha-k_lin)s-..."""
    return -alpha * alpha * e - k_sw * sw - k_lin * s


def accel_as_printed_altitude(e, s, alpha, k_sw, k_lin, sw):
    """eq (41) as printed, bracket minus g: -k8 s8 - alpha7 z8 - alpha7^2 z7 - k7 sign(s8), z8 = s8."""
    return -k_lin * s - alpha * s - alpha * alpha * e - k_sw * sw


def lyapunov(e, s):
    """V = (e^2 + s^2)/2, eqs (28), (39)."""
    return 0.5 * (e * e + s * s)


def lyapunov_rate(e, s, alpha, k_sw, k_lin, sw):
    """V_dot on the ideal closed loop (errata E20): -alpha e^2 - e s - k_sw s sw(s) - k_lin s^2."""
    return -alpha * e * e - e * s - k_sw * s * sw - k_lin * s * s
