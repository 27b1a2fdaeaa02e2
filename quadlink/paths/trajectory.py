"""Analytic trajectories with exact velocity and acceleration, NED metres relative to the start.

Both start and end at rest at the start point: the phase theta(t) accelerates with a smoothstep over `ramp_s`,
cruises at 2 pi / period, and decelerates with the mirrored smoothstep, so position, velocity and acceleration
are continuous (the jerk is bounded) and the laws get feasible feed-forward terms (the paper's laws carry the
reference's first and second derivatives). With p(theta) the curve,
    v = p'(theta) theta_dot,     a = p''(theta) theta_dot^2 + p'(theta) theta_ddot        (chain rule)

    circle:radius=R,period=T[,laps=N,ramp=S,down=D,yaw=DEG]     centre R metres south of the start, counter-
                                                                clockwise seen from above (north, then west)
    figure8:size=A,period=T[,laps=N,ramp=S,down=D,yaw=DEG]      north = A sin(theta), east = A/2 sin(2 theta)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadlink.paths.waypoints import PathError

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class PathSample:
    """One instant of a path, NED relative to the start."""
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    acc_ned_m_s2: Vec3
    yaw_rad: float


@dataclass(frozen=True)
class _Phase:
    """theta(t) with a smoothstep ramp up, a cruise at omega and a mirrored ramp down; total angle laps*2 pi."""
    period_s: float
    laps: float
    ramp_s: float

    @property
    def omega(self) -> float:
        return 2.0 * math.pi / self.period_s

    @property
    def cruise_s(self) -> float:
        return self.laps * self.period_s - self.ramp_s

    @property
    def duration_s(self) -> float:
        return 2.0 * self.ramp_s + self.cruise_s

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(theta [rad], theta_dot [rad/s], theta_ddot [rad/s^2]) at t [s]."""
        w, tau, tc = self.omega, self.ramp_s, self.cruise_s
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t <= tau:       # s(u) = 3u^2 - 2u^3, integral tau (u^3 - u^4 / 2); '<=': with no cruise (ramp = laps x
            #                period) t = ramp fell to the mirror branch, which called itself at t again: RecursionError
            u = t / tau
            return w * tau * (u ** 3 - 0.5 * u ** 4), w * (3 * u * u - 2 * u ** 3), w * (6 * u - 6 * u * u) / tau
        if t < tau + tc:
            return w * (0.5 * tau + (t - tau)), w, 0.0
        total = self.laps * 2.0 * math.pi
        if t < self.duration_s:                      # mirror image of the ramp up, counted back from the end
            th, thd, thdd = self(self.duration_s - t)
            return total - th, thd, -thdd
        return total, 0.0, 0.0


class _Curve:
    phase: _Phase
    down_m: float
    yaw_rad: float

    @property
    def duration_s(self) -> float:
        return self.phase.duration_s

    def _curve(self, th: float) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        raise NotImplementedError

    def sample(self, t_s: float) -> PathSample:
        th, thd, thdd = self.phase(t_s)
        (n, e), (dn, de), (ddn, dde) = self._curve(th)
        return PathSample((n, e, self.down_m), (dn * thd, de * thd, 0.0),
                          (ddn * thd * thd + dn * thdd, dde * thd * thd + de * thdd, 0.0), self.yaw_rad)

    def max_speed_m_s(self) -> float:
        return max(math.hypot(*self.sample(self.phase.ramp_s + k * self.phase.period_s / 64).vel_ned_m_s[:2])
                   for k in range(64))


class Circle(_Curve):
    """A horizontal circle through the start, centre `radius_m` south of it."""

    def __init__(self, radius_m: float, period_s: float, laps: float = 1.0, ramp_s: float | None = None,
                 down_m: float = 0.0, yaw_deg: float = 0.0):
        self.radius_m = radius_m
        self.phase, self.down_m, self.yaw_rad = _make_phase(period_s, laps, ramp_s), down_m, math.radians(yaw_deg)
        _positive("radius", radius_m)

    def _curve(self, th):
        r = self.radius_m
        # centre (-r, 0): p = (r cos th - r, -r sin th) starts at the origin heading west (counter-clockwise)
        return ((r * math.cos(th) - r, -r * math.sin(th)), (-r * math.sin(th), -r * math.cos(th)),
                (-r * math.cos(th), r * math.sin(th)))


class Figure8(_Curve):
    """A lemniscate of Gerono through the start: north = A sin th, east = A/2 sin 2 th."""

    def __init__(self, size_m: float, period_s: float, laps: float = 1.0, ramp_s: float | None = None,
                 down_m: float = 0.0, yaw_deg: float = 0.0):
        self.size_m = size_m
        self.phase, self.down_m, self.yaw_rad = _make_phase(period_s, laps, ramp_s), down_m, math.radians(yaw_deg)
        _positive("size", size_m)

    def _curve(self, th):
        a = self.size_m
        return ((a * math.sin(th), 0.5 * a * math.sin(2 * th)), (a * math.cos(th), a * math.cos(2 * th)),
                (-a * math.sin(th), -2.0 * a * math.sin(2 * th)))


def _positive(name, v):
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise PathError(f"trajectory {name} must be a finite number > 0, got {v!r}")


def _make_phase(period_s, laps, ramp_s) -> _Phase:
    _positive("period", period_s)
    _positive("laps", laps)
    ramp = period_s / 4.0 if ramp_s is None else ramp_s
    if not (isinstance(ramp, (int, float)) and math.isfinite(ramp) and 0 < ramp <= laps * period_s):
        raise PathError(f"trajectory ramp must be > 0 and <= laps x period ({laps * period_s:g} s), got {ramp!r}")
    return _Phase(float(period_s), float(laps), float(ramp))


TRAJECTORIES = {"circle": (Circle, "radius"), "figure8": (Figure8, "size")}
_KEYS = {"radius": "radius_m", "size": "size_m", "period": "period_s", "laps": "laps", "ramp": "ramp_s",
         "down": "down_m", "yaw": "yaw_deg"}


def parse_trajectory(spec: str) -> Circle | Figure8:
    """'circle:radius=2,period=8' -> Circle(...). One-line PathError naming the bad part."""
    kind, _, rest = spec.partition(":")
    if kind not in TRAJECTORIES:
        raise PathError(f"trajectory kind must be one of {', '.join(TRAJECTORIES)}, got {kind!r}")
    cls, size_key = TRAJECTORIES[kind]
    kwargs: dict = {}
    for part in filter(None, rest.split(",")):
        key, eq, val = part.partition("=")
        if not eq or key not in _KEYS or (key in ("radius", "size") and key != size_key):
            allowed = [k for k in _KEYS if k not in ("radius", "size") or k == size_key]
            raise PathError(f"trajectory {kind}: unknown parameter {part!r} (expected {', '.join(allowed)})")
        try:
            num = float(val)
        except ValueError:
            raise PathError(f"trajectory {kind}: {key} must be a number, got {val!r}") from None
        if not math.isfinite(num):
            raise PathError(f"trajectory {kind}: {key} must be finite, got {val!r}")
        kwargs[_KEYS[key]] = num
    for need in (size_key, "period"):
        if _KEYS[need] not in kwargs:
            raise PathError(f"trajectory {kind}: missing {need}= (e.g. {kind}:{size_key}=2,period=8)")
    traj = cls(**kwargs)        # type: ignore[call-arg]  # cls: Circle or Figure8, keys checked above
    _check_flyable(spec, traj)
    return traj                 # type: ignore[return-value]


MAX_DURATION_S = 3600.0        # one flight; the fence samples the path every 0.1 s before arming
MAX_EXTENT_M = 10_000.0        # size/radius/down: as sim_vehicle's setpoint limit
MAX_SPEED_M_S = 30.0           # no multicopter autopilot flies faster (PX4 MPC_XY_VEL_MAX <= 20, ArduPilot ~ 20-50)
MAX_ACCEL_M_S2 = 20.0          # 2 g horizontal: a 63 deg tilt at hover thrust; beyond it the feed-forward is fiction


def _check_flyable(spec: str, traj) -> None:
    """Refuse a spec whose numbers are finite but not a flight: period 1e-300 (6e300 rad/s), laps 1e300 (the fence
    sampling of its 8e300 s never ends), radius 1e300. One line naming the spec and the figure."""
    size = traj.radius_m if isinstance(traj, Circle) else traj.size_m
    if max(size, abs(traj.down_m)) > MAX_EXTENT_M:
        raise PathError(f"trajectory {spec!r}: size/radius and down must be within {MAX_EXTENT_M:g} m")
    if traj.duration_s > MAX_DURATION_S:
        raise PathError(f"trajectory {spec!r}: lasts {traj.duration_s:g} s (laps x period + ramp); at most "
                        f"{MAX_DURATION_S:g} s")
    ph = traj.phase
    n = 128
    ts = [(ph.ramp_s + ph.period_s) * k / n for k in range(n + 1)]      # the ramp up and a cruise lap
    ts += [ph.ramp_s * k / 16 for k in range(1, 16)]                       # the ramp's own peak (ramp 1e-300)
    samples = [traj.sample(t) for t in ts]
    v = max(math.hypot(*s.vel_ned_m_s[:2]) for s in samples)
    a = max(math.hypot(*s.acc_ned_m_s2[:2]) for s in samples)
    if not v <= MAX_SPEED_M_S:
        raise PathError(f"trajectory {spec!r}: peak speed {v:.3g} m/s is above {MAX_SPEED_M_S:g} m/s "
                        f"(a longer period or a smaller size)")
    if not a <= MAX_ACCEL_M_S2:
        raise PathError(f"trajectory {spec!r}: peak acceleration {a:.3g} m/s^2 is above {MAX_ACCEL_M_S2:g} m/s^2 "
                        f"(a longer period or ramp, or a smaller size)")
