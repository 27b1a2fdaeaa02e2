"""Collective force [N] <-> the normalized thrust setpoint an autopilot accepts (issue 14 item 4).

The setpoint goes through the autopilot's output stage to the ESCs, and the motors turn the ESC command into
thrust. quadlink models both:

  the output stage (`OutputChain`, from the parameters the autopilot reports)
    PX4 (mixer_module / FunctionMotors)          command = the u with THR_MDL_FAC u^2 + (1 - THR_MDL_FAC) u = setpoint
    ArduPilot (AP_MotorsMulticopter::thrust_to_actuator, no battery scaling)
                                                 command = MOT_SPIN_MIN + (MOT_SPIN_MAX - MOT_SPIN_MIN) r,
                                                 r the root of MOT_THST_EXPO r^2 + (1 - MOT_THST_EXPO) r = setpoint
  the motors                                     thrust = T_max ((1 - k) c + k c^2) for ESC command c in [0, 1],
                                                 T_max the airframe's 4 b w_max^2 (the force the position loop
                                                 plans with), k from the hover point: the command the output
                                                 stage gives the reported hover setpoint (MPC_THR_HOVER /
                                                 MOT_THST_HOVER) must hold the weight
                                                 (k = (c_h - W / T_max) / (c_h - c_h^2), clipped to [0, 1]).

Why: the autopilot linearizes the setpoint for the motors *it* assumes. ArduPilot assumes no thrust at
MOT_SPIN_MIN and full thrust at MOT_SPIN_MAX along MOT_THST_EXPO; the bundled ArduPilot (MOT_THST_EXPO 0.65,
SPIN 0.15..0.95 on motors of k = 0.5) gives 1.1 N at setpoint 0 and 11.9 N at 1, where the straight line
through the hover point said 0 and 15.0 N: quadlink's climbs got 0.85 of the thrust they asked for and a braked
climb (setpoint 0) got 1.1 N instead of none (docs/history/flying-real-vehicles-sessions.md 11.6). A PX4 whose THR_MDL_FAC matches
its motors is the straight line either way (k comes out as THR_MDL_FAC).

`ThrustMap` holds the curve (a table, linear between 257 points) and an in-flight scale; `HoverEstimator`
corrects the scale near hover from the vertical acceleration, like PX4's hover thrust estimator (MPC_USE_HTE).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

TABLE_POINTS = 257
OUTPUT_CHAINS = ("linear", "px4", "ardupilot")


def quadratic_inverse(t: float, k: float, k_linear: float = 1e-9) -> float:
    """The c in [0, 1] with k c^2 + (1 - k) c = t (t clipped to [0, 1]; k in -1..1, |k| <= k_linear: the line).
    PX4's THR_MDL_FAC and ArduPilot's MOT_THST_EXPO are both this curve."""
    t = 0.0 if not t > 0.0 else 1.0 if t > 1.0 else t
    if abs(k) <= k_linear:
        return t
    b = 1.0 - k
    c = (-b + math.sqrt(max(0.0, b * b + 4.0 * k * t))) / (2.0 * k)
    return 0.0 if c < 0.0 else 1.0 if c > 1.0 else c


@dataclass(frozen=True)
class OutputChain:
    """The autopilot's output stage from the collective setpoint to the ESC command (module docstring)."""
    kind: str = "linear"
    thr_mdl_fac: float = 0.0      # PX4 THR_MDL_FAC
    expo: float = 0.0             # ArduPilot MOT_THST_EXPO
    spin_min: float = 0.0         # ArduPilot MOT_SPIN_MIN
    spin_max: float = 1.0         # ArduPilot MOT_SPIN_MAX

    def __post_init__(self):
        if self.kind not in OUTPUT_CHAINS:
            raise ValueError(f"output chain kind must be one of {', '.join(OUTPUT_CHAINS)}, got {self.kind!r}")
        if not 0.0 <= self.thr_mdl_fac <= 1.0:
            raise ValueError(f"THR_MDL_FAC must be in 0..1, got {self.thr_mdl_fac!r}")
        if not -1.0 <= self.expo <= 1.0:
            raise ValueError(f"MOT_THST_EXPO must be in -1..1, got {self.expo!r}")
        if not 0.0 <= self.spin_min < self.spin_max <= 1.0:
            raise ValueError(f"MOT_SPIN_MIN/MAX must satisfy 0 <= min < max <= 1, got {self.spin_min!r}, "
                             f"{self.spin_max!r}")

    def command(self, u: float) -> float:
        """ESC command (0..1) for the setpoint u (0..1)."""
        if self.kind == "px4":
            return quadratic_inverse(u, self.thr_mdl_fac)
        if self.kind == "ardupilot":
            r = quadratic_inverse(u, self.expo, k_linear=1e-6)
            return self.spin_min + (self.spin_max - self.spin_min) * r
        return 0.0 if not u > 0.0 else 1.0 if u > 1.0 else u


def chain_from_params(model: str, values: dict) -> OutputChain:
    """The OutputChain of an autopilot profile's response model ("px4", "ardupilot"; anything else: linear) from
    the reported parameters (name -> value or None; missing: the autopilot's shipped default)."""
    def get(name, default):
        v = values.get(name)
        return float(v) if v is not None else default
    if model == "px4":
        return OutputChain("px4", thr_mdl_fac=min(1.0, max(0.0, get("THR_MDL_FAC", 0.0))))
    if model == "ardupilot":
        lo, hi = get("MOT_SPIN_MIN", 0.15), get("MOT_SPIN_MAX", 0.95)
        if not 0.0 <= lo < hi <= 1.0:
            lo, hi = 0.15, 0.95
        return OutputChain("ardupilot", expo=min(1.0, max(-1.0, get("MOT_THST_EXPO", 0.65))), spin_min=lo,
                           spin_max=hi)
    return OutputChain()


def motor_factor_from_hover(command_hover: float, weight_fraction: float) -> float:
    """k in [0, 1] with (1 - k) c + k c^2 = weight_fraction at the hover command c (module docstring)."""
    c = command_hover
    if not 0.0 < c < 1.0:
        return 0.0
    k = (c - weight_fraction) / (c - c * c)
    return 0.0 if k < 0.0 else 1.0 if k > 1.0 else k


def force_curve(chain: OutputChain, hover_u: float, weight_N: float, thrust_max_N: float):
    """(force(u) [N] for u in [0, 1], the motor factor k): the chain, then the motors fitted to the hover point,
    scaled so that force(hover_u) = weight_N exactly (when k had to be clipped)."""
    if not (thrust_max_N > weight_N > 0.0):
        raise ValueError(f"thrust_max_N must exceed weight_N > 0, got {thrust_max_N!r}, {weight_N!r}")
    k = motor_factor_from_hover(chain.command(hover_u), weight_N / thrust_max_N)

    def raw(u):
        c = chain.command(u)
        return thrust_max_N * ((1.0 - k) * c + k * c * c)
    f_h = raw(hover_u)
    s = weight_N / f_h if f_h > 0.0 else 1.0
    return (lambda u: s * raw(u)), k


class ThrustMap:
    """Collective force [N] <-> the normalized thrust setpoint the autopilot accepts: the line through the hover
    point (rel = curve_fac u^2 + (1 - curve_fac) u), or a measured/modelled force(u) (force_curve above)."""

    def __init__(self, hover_u: float, weight_N: float, curve_fac: float = 0.0, force=None):
        if not 0.05 <= hover_u <= 0.95:
            raise ValueError(f"hover throttle {hover_u!r} is outside 0.05..0.95")
        if not 0.0 <= curve_fac <= 1.0:
            raise ValueError(f"thrust curve factor must be in 0..1, got {curve_fac!r}")
        self.fac, self.weight_N = curve_fac, weight_N
        self.hover_u0 = hover_u
        self._us = self._fs = None
        if force is not None:
            n = TABLE_POINTS - 1
            us = [i / n for i in range(n + 1)]
            fs = [float(force(u)) for u in us]
            if not all(math.isfinite(v) and v >= 0.0 for v in fs) or any(b <= a for a, b in zip(fs, fs[1:])):
                raise ValueError("thrust curve must be finite, >= 0 and increasing on 0..1")
            self._us, self._fs = us, fs
            self.force_max_N = fs[-1]
        else:
            self.force_max_N = weight_N / self._rel(hover_u)     # force at setpoint 1 [N]
        self.scale = 1.0            # in-flight correction (HoverEstimator): true force / modelled force

    def _rel(self, u):
        fs = self._fs
        if fs is None:
            return self.fac * u * u + (1.0 - self.fac) * u
        u = 0.0 if not u > 0.0 else 1.0 if u > 1.0 else u
        n = len(fs) - 1
        x = u * n
        i = min(int(x), n - 1)
        return (fs[i] + (x - i) * (fs[i + 1] - fs[i])) / self.force_max_N

    @property
    def force_min_N(self) -> float:
        """Force at setpoint 0 (ArduPilot: MOT_SPIN_MIN still spins the motors) [N], in-flight scale included."""
        return self.scale * (self._fs[0] if self._fs is not None else 0.0)

    def force(self, u: float) -> float:
        return self.scale * self.force_max_N * self._rel(u)

    def setpoint(self, force_N: float) -> float:
        fs = self._fs
        if fs is not None:
            f = force_N / self.scale
            if f <= fs[0]:
                return 0.0
            if f >= fs[-1]:
                return 1.0
            j = bisect.bisect_right(fs, f)            # fs[j - 1] <= f < fs[j]
            n = len(fs) - 1
            return (j - 1 + (f - fs[j - 1]) / (fs[j] - fs[j - 1])) / n
        rel = force_N / (self.scale * self.force_max_N)
        rel = 0.0 if rel < 0.0 else 1.0 if rel > 1.0 else rel
        f = self.fac
        if f <= 1e-9:
            return rel
        b = 1.0 - f
        return (-b + math.sqrt(b * b + 4.0 * f * rel)) / (2.0 * f)

    @property
    def hover_u(self) -> float:
        return self.setpoint(self.weight_N)


class HoverEstimator:
    """In-flight estimate of ThrustMap.scale from the vertical acceleration (the velocity's finite difference
    over >= span_s of vehicle time): a_z + g = cos(phi) cos(theta) * force / m, with force the map's force of
    the mean setpoint sent over the span, low-passed with tau_s, updated only while airborne (the caller's
    decision) and away from the thrust limits."""

    def __init__(self, tmap: ThrustMap, mass_kg: float, gravity_m_s2: float, *, tau_s: float = 0.8,
                 span_s: float = 0.05, bounds=(0.6, 1.6)):
        self.tmap, self.m, self.g = tmap, mass_kg, gravity_m_s2
        self.tau_s, self.span_s, self.bounds = tau_s, span_s, bounds
        self._prev = None           # (t, vz) at the start of the span
        self._sum_rel, self._n = 0.0, 0
        self.updates = 0
        self.az_max = 1.5           # [m/s^2] vertical accelerations beyond this are not used

    def reset(self):
        self._prev = None
        self._sum_rel, self._n = 0.0, 0

    def command(self, u: float) -> None:
        """A setpoint u was sent (every tick)."""
        if 0.05 < u < 0.95:
            self._sum_rel += self.tmap._rel(u)
            self._n += 1
        else:
            self._n = -10 ** 9           # near a limit: this span is not used

    def observe(self, t: float, vz: float, cc: float) -> None:
        """A measured sample: vehicle time t, vertical speed vz (up), cc = cos(phi) cos(theta)."""
        p = self._prev
        if p is None or t < p[0]:
            self._prev = (t, vz)
            self._sum_rel, self._n = 0.0, 0
            return
        dt = t - p[0]
        if dt < self.span_s:
            return
        n, s = self._n, self._sum_rel
        self._prev = (t, vz)
        self._sum_rel, self._n = 0.0, 0
        if dt > 0.5 or cc < 0.7 or n <= 0:
            return
        modelled = cc * self.tmap.force_max_N * (s / n) / self.m
        if modelled <= 0.1:
            return
        az = (vz - p[1]) / dt
        if abs(az) > self.az_max:
            return                  # only near hover: a thrust curve that is not a straight line must not bias
        target = (az + self.g) / modelled   # the scale at hover with what it does at full climb or braking
        a = min(1.0, dt / self.tau_s)
        sc = self.tmap.scale + a * (target - self.tmap.scale)
        self.tmap.scale = min(self.bounds[1], max(self.bounds[0], sc))
        self.updates += 1
