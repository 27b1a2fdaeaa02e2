"""The vehicle state as one type, for one vehicle (VehicleState) and for N at once (StateBatch).

The model integrates a 12-number list in the paper's order (quadlink.core.model: PHI, P, THETA, Q, PSI, R,
Z, VZ, X, VX, Y, VY) because that is fastest in pure Python; everything *outside* the integrator speaks this
type, which names every quantity with its unit and says which frame it is in:

    frame "paper"    world NWU (x North, y West, z up), body FLU, ZYX Euler (phi, theta, psi)
    frame "mavlink"  world NED, body FRD, ZYX Euler (roll, pitch, yaw) as MAVLink sends them

quadlink.core.frames converts between the two (`to_mavlink`, `to_paper`); it is the only place a sign flips.
Euler rates are taken equal to the body rates (the paper's small-angle assumption, docs/model.md).

`omega_rel_rad_s` is the rotor-speed imbalance Omega = w2 + w4 - w1 - w3 (errata E9) when the rotor speeds are
known (the offline loops, the bundled vehicle's onboard loop, its ESC telemetry), else 0: the SMC's attitude law
cancels the gyroscopic term a2 q Omega with it. It is the same in both frames (a sum of speeds).

The hot loops build one VehicleState per tick straight from the integrator's list (`from_model`); that list is
kept (not copied) so a controller can read it back without rebuilding it (`model_view`): the integrator never
modifies a state list in place (rk4_steps returns a new one), and nobody may modify the returned list.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from quadlink.core.model import N_STATE, P, PHI, PSI, Q, R, THETA, VX, VY, VZ, X, Y, Z

if TYPE_CHECKING:                 # numpy only where a batch is built: `import numpy` costs every process ~50 ms
    import numpy as np

Frame = Literal["paper", "mavlink"]
FRAMES = ("paper", "mavlink")
Vec3 = tuple[float, float, float]


_new = object.__new__


@dataclass(frozen=True)
class VehicleState:
    """One vehicle at one instant. Vectors are (x, y, z) of `frame`; angles ZYX Euler."""
    position_m: Vec3
    velocity_m_s: Vec3
    attitude_rad: Vec3          # (roll, pitch, yaw) = (phi, theta, psi) in the paper frame
    rates_rad_s: Vec3           # body rates (p, q, r): FLU in the paper frame, FRD in the MAVLink frame
    t_s: float = 0.0            # time of the sample on the clock of whoever measured it [s]
    frame: Frame = "paper"
    omega_rel_rad_s: float = 0.0   # rotor-speed imbalance w2 + w4 - w1 - w3 (E9); 0 when unknown
    _model: list | None = field(default=None, repr=False, compare=False)   # the integrator's list, if built from one

    def __post_init__(self):
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {', '.join(FRAMES)}, got {self.frame!r}")

    # -- the model's 12-list (paper frame only) ---------------------------------------------------
    @classmethod
    def from_model(cls, x, t_s: float = 0.0, omega_rel_rad_s: float = 0.0) -> VehicleState:
        """From the model's state list (paper frame, quadlink.core.model order); keeps `x` for model_view().

        The hot loops call this once per tick: it fills the frozen instance's __dict__ in one call (the frame
        is "paper" by construction, so there is nothing to validate) -- 4x cheaper than the generated __init__."""
        s = _new(cls)
        s.__dict__.update(position_m=(x[X], x[Y], x[Z]), velocity_m_s=(x[VX], x[VY], x[VZ]),
                          attitude_rad=(x[PHI], x[THETA], x[PSI]), rates_rad_s=(x[P], x[Q], x[R]), t_s=t_s,
                          frame="paper", omega_rel_rad_s=omega_rel_rad_s, _model=x)
        return s

    def model_view(self):
        """The model's 12-list for reading (the list this state was built from, else a new one); do not modify."""
        return self._model if self._model is not None else self.to_model()

    def with_time(self, t_s: float) -> VehicleState:
        return VehicleState(self.position_m, self.velocity_m_s, self.attitude_rad, self.rates_rad_s, t_s,
                            self.frame, self.omega_rel_rad_s, self._model)

    def to_model(self) -> list:
        """The model's state list; only a paper-frame state has one (convert with frames.to_paper first)."""
        if self.frame != "paper":
            raise ValueError("to_model() needs a paper-frame state: convert with quadlink.core.frames.to_paper")
        x = [0.0] * N_STATE
        (x[X], x[Y], x[Z]), (x[VX], x[VY], x[VZ]) = self.position_m, self.velocity_m_s
        (x[PHI], x[THETA], x[PSI]), (x[P], x[Q], x[R]) = self.attitude_rad, self.rates_rad_s
        return x

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in self.position_m + self.velocity_m_s + self.attitude_rad
                   + self.rates_rad_s + (self.t_s,))


@dataclass(frozen=True, slots=True)
class StateBatch:
    """N vehicles at one instant, struct of arrays: every field is an (N, 3) array (t_s: (N,) or scalar)."""
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    attitude_rad: np.ndarray
    rates_rad_s: np.ndarray
    t_s: np.ndarray | float = 0.0
    frame: Frame = "paper"
    omega_rel_rad_s: np.ndarray | float = 0.0
    _model: list | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        import numpy as np
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {', '.join(FRAMES)}, got {self.frame!r}")
        n = np.shape(self.position_m)[0]
        for name in ("position_m", "velocity_m_s", "attitude_rad", "rates_rad_s"):
            if np.shape(getattr(self, name)) != (n, 3):
                raise ValueError(f"StateBatch.{name} must have shape ({n}, 3), got {np.shape(getattr(self, name))}")

    def __len__(self) -> int:
        import numpy as np
        return int(np.shape(self.position_m)[0])

    @classmethod
    def from_model(cls, x, t_s=0.0, omega_rel_rad_s=0.0) -> StateBatch:
        """From the batch engine's state: a sequence of 12 (N,) arrays in quadlink.core.model order (kept)."""
        import numpy as np
        return cls(np.stack([x[X], x[Y], x[Z]], 1), np.stack([x[VX], x[VY], x[VZ]], 1),
                   np.stack([x[PHI], x[THETA], x[PSI]], 1), np.stack([x[P], x[Q], x[R]], 1), t_s, "paper",
                   omega_rel_rad_s, x)

    def model_view(self):
        """The 12 (N,) arrays for reading (the ones this batch was built from, else new ones); do not modify."""
        return self._model if self._model is not None else self.to_model()

    def to_model(self) -> list:
        if self.frame != "paper":
            raise ValueError("to_model() needs a paper-frame state: convert with quadlink.core.frames.to_paper")
        x = [None] * N_STATE
        x[X], x[Y], x[Z] = self.position_m.T
        x[VX], x[VY], x[VZ] = self.velocity_m_s.T
        x[PHI], x[THETA], x[PSI] = self.attitude_rad.T
        x[P], x[Q], x[R] = self.rates_rad_s.T
        return x

    def vehicle(self, i: int) -> VehicleState:
        import numpy as np
        t = self.t_s if np.ndim(self.t_s) == 0 else self.t_s[i]
        om = self.omega_rel_rad_s if np.ndim(self.omega_rel_rad_s) == 0 else self.omega_rel_rad_s[i]
        return VehicleState(tuple(map(float, self.position_m[i])), tuple(map(float, self.velocity_m_s[i])),
                            tuple(map(float, self.attitude_rad[i])), tuple(map(float, self.rates_rad_s[i])),
                            float(t), self.frame, float(om))
