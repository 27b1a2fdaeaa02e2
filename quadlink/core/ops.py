"""The few elementwise operations the shared equations need, for floats (SCALAR) and arrays (numpy).

Model, controller and mixer are written once against this small namespace, so the single-vehicle path
runs on plain Python floats (fast for one vehicle) and the batch path on numpy arrays (fast for many),
with the same lines of code (issue 6: "one implementation that works on arrays").
"""
import math


def _sign(v):
    return 1.0 if v > 0.0 else -1.0 if v < 0.0 else 0.0 * v    # float, also for numpy scalars


def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


class SCALAR:
    sin, cos, tan, sqrt, asin, atan2, tanh, fabs = (math.sin, math.cos, math.tan, math.sqrt, math.asin,
                                                   math.atan2, math.tanh, math.fabs)
    minimum, maximum = min, max
    sign = staticmethod(_sign)
    clip = staticmethod(_clip)

    @staticmethod
    def where(cond, a, b):
        return a if cond else b


def _array_ops():
    import numpy as np

    def cos_from_sin(x, s):
        """cos(x) given s = sin(x), for angles that are mostly small (a vehicle's roll and pitch): sqrt(1 - s^2),
        within an ulp or two of cos(x) for |x| <= 1 rad, and cos(x) itself for any element outside that (a
        tumbling vehicle), element by element, so each value depends only on its own x. np.cos is ~15 ns per
        float64 element here, the identity ~2 ns: the batch engine's physics spends most of its time in trig
        (bench/batch.py, docs/batch.md "Throughput")."""
        c = np.sqrt(1.0 - s * s)
        big = np.abs(x) > 1.0
        if big.any():
            c = np.where(big, np.cos(x), c)
        return c

    class ARRAY:
        sin, cos, tan, sqrt, asin, atan2, tanh, fabs = (np.sin, np.cos, np.tan, np.sqrt, np.arcsin, np.arctan2,
                                                       np.tanh, np.abs)
        minimum, maximum, sign, clip, where = np.minimum, np.maximum, np.sign, np.clip, np.where
        cos_tilt = staticmethod(cos_from_sin)
    ARRAY.__qualname__ = "ARRAY"
    return ARRAY


def __getattr__(name):
    """ARRAY is built on first use: numpy costs every process ~50 ms to import, and one vehicle (the flight, the
    bundled vehicle) never needs it."""
    if name == "ARRAY":
        global ARRAY
        ARRAY = _array_ops()
        return ARRAY
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def wrap_angle(e, ops=SCALAR):
    """Angle wrapped to [-pi, pi] (floats or arrays)."""
    two_pi = 2.0 * math.pi
    if ops is SCALAR:
        return e - two_pi * round(e / two_pi)
    import numpy as np
    return e - two_pi * np.round(e / two_pi)
