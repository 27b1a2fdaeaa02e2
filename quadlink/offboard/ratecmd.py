"""Body-rate setpoints for a vehicle whose rate loop is a known proportional law: the rate command that makes
the vehicle's own rate loop produce the angular acceleration quadlink's attitude law asks for (issue 14,
the RotorPy vehicle's rates output).

RotorPy's `Multirotor` in `cmd_ctbr` (rotorpy/vehicles/multirotor.py, `get_cmd_motor_speeds`):

    w_err = w - w_cmd;  M = I (-k_w w_err)          (no gyroscopic feed-forward, no integrator, no rate limit)
    [T, M] -> rotor forces through TM_to_f -> rotor speeds sqrt(f / k_eta), clipped to [min, max]
    I w' = M - w x I w                              (its rigid body; the rotors follow with tau_m = 5 ms)

so, while no rotor saturates, the body rates obey exactly

    w' = k_w (w_cmd - w) - I^-1 (w x I w).

As a *rate* loop with RotorPy's shipped k_w = 1 (hummingbird_params, and Multirotor's default) that is a
first-order lag of 1 s: flown as a rate loop (`rate_sp = k_att e + feed-forward`, what quadlink does for PX4 and
ArduPilot) the attitude loop around it must be slower still, and the position loop slower again (0 of 8 steps
within 2 x offline, 2.4-6 x). But the same law is a *torque* interface in disguise: the moment is
I k_w (w_cmd - w), proportional to the difference between the command and the present rate, whatever k_w is.
Sending

    w_cmd = w + a_cmd / k_w,       a_cmd = the angular acceleration the paper's attitude SMC asks for
                                           (b1 U2, b2 U3, b3 U4 = U / I: eqs (30), (35), gyroscopic terms included)

gives w' = a_cmd: the vehicle flies quadlink's attitude SMC as with the actuator output, and RotorPy's own
inertia cancels (M = I_true a_cmd), so only k_w must be known (read from the vehicle: RPY_K_W). w is the
propagated state (offboard/predict.py models RotorPy's rate loop with the same k_w, so the horizon is exact).
Errors: a rate measured dt late moves the moment by I k_w w' dt, i.e. a fraction k_w dt of it (k_w = 1: 0.4 %
per 4 ms tick; k_w = 46.6: 19 %, still a torque command).

Limits, both physical, applied to w_cmd:

* the link: the bundled vehicle (sim_vehicle's SET_ATTITUDE_TARGET decoder) refuses body rates beyond 20 rad/s,
  so |w_cmd| <= rate_max and |a_cmd| <= k_w (rate_max - |w|): with k_w = 1 about 18 rad/s^2 at 2 rad/s -- the
  offline flights of the matrix's steps ask for at most 10-19 rad/s^2 (measured: docs/flying-real-vehicles.md);
* a freeze of quadlink (offboard/freeze.py holds the setpoints safe for hold_s): a rate command held for T
  through this loop gives  phi(T) = phi0 + g w0 + b w_cmd,  g = (1 - e^(-k_w T)) / k_w,  b = T - g
  (k_w -> inf: g -> 0, b -> T, the fast-loop bound of FreezeGovernor.rate_bound); w_cmd is clipped so that
  |phi(T)| <= tilt_safe (roll and pitch); and the part of it that tilts toward the target is limited as the guard
  limits a held fast-loop rate (FreezeGovernor.rate_bound_xy), applied to the constant rate that tilts as far over
  T (held_rates / command_for_held): without it a 0.6 s freeze mid-way through the (3, -2, -4) step pitched the
  vehicle to 29 deg toward the target at 2.2 m/s, 6.8 m past the path.
"""
from __future__ import annotations

import math

LINK_RATE_MAX_RAD_S = 19.5       # under the 20 rad/s sim_vehicle's SET_ATTITUDE_TARGET decoder accepts
RATE_FLOOR_RAD_S = 0.05          # a freeze bound never closes the command range tighter than this


class RateLoopInversion:
    """w_cmd = w + a_cmd / k_w for a rate loop w' = k_w (w_cmd - w) (module docstring)."""

    def __init__(self, k_w_1_s: float, b_1_kg_m2, rate_max_rad_s: float = LINK_RATE_MAX_RAD_S):
        if not (isinstance(k_w_1_s, (int, float)) and math.isfinite(k_w_1_s) and k_w_1_s > 0.0):
            raise ValueError(f"k_w must be a finite number > 0 1/s, got {k_w_1_s!r}")
        if not (math.isfinite(rate_max_rad_s) and rate_max_rad_s > 0.0):
            raise ValueError(f"rate_max_rad_s must be a finite number > 0, got {rate_max_rad_s!r}")
        self.k_w = float(k_w_1_s)
        self.b = tuple(float(v) for v in b_1_kg_m2)        # 1/Ixx, 1/Iyy, 1/Izz: U -> angular acceleration
        self.rate_max = float(rate_max_rad_s)
        self.hold_s = 0.0                                   # > 0: keep a held command safe (set_freeze)
        self.tilt_safe = math.inf
        self._g = self._beta = 0.0
        self.n_link_limited = 0
        self.n_freeze_limited = 0

    def set_freeze(self, hold_s: float, tilt_safe_rad: float) -> None:
        """Bound each roll/pitch command so that holding it for hold_s keeps the tilt within tilt_safe_rad."""
        self.hold_s, self.tilt_safe = float(hold_s), float(tilt_safe_rad)
        k, t = self.k_w, self.hold_s
        self._g = -math.expm1(-k * t) / k if k * t > 1e-9 else t
        self._beta = max(t - self._g, 1e-9)

    def tilt_after_hold(self, angle_rad: float, rate_rad_s: float, cmd_rad_s: float) -> float:
        """The angle after holding cmd_rad_s for hold_s from (angle, rate) through the rate loop."""
        return angle_rad + self._g * rate_rad_s + self._beta * cmd_rad_s

    def _freeze_bound(self, cmd: float, angle: float, rate: float) -> float:
        if self.hold_s <= 0.0:
            return cmd
        base = angle + self._g * rate
        lo = (-self.tilt_safe - base) / self._beta
        hi = (self.tilt_safe - base) / self._beta
        lo, hi = min(lo, -RATE_FLOOR_RAD_S), max(hi, RATE_FLOOR_RAD_S)
        if cmd < lo or cmd > hi:
            self.n_freeze_limited += 1
            return lo if cmd < lo else hi
        return cmd

    def command(self, st, u_torque_N_m) -> tuple:
        """Body rates (p, q, r) [rad/s] to send, from the (propagated) paper-frame state st and the attitude SMC's
        torques (U2, U3, U4) [N m]."""
        k, b, m = self.k_w, self.b, self.rate_max
        w = (st[1], st[3], st[5])
        out = []
        for i in range(3):
            c = w[i] + b[i] * u_torque_N_m[i] / k
            if i < 2:
                c = self._freeze_bound(c, st[2 * i], w[i])
            if c > m or c < -m:
                self.n_link_limited += 1
                c = m if c > m else -m
            out.append(c)
        return tuple(out)

    def held_rates(self, st, cmd) -> tuple:
        """(p, q) of the constant rates that tilt as far over hold_s as holding cmd does through this loop:
        ((phi(T) - phi0) / T, (theta(T) - theta0) / T) -- what FreezeGovernor.rate_bound_xy reasons about."""
        t = self.hold_s
        return ((self._g * st[1] + self._beta * cmd[0]) / t, (self._g * st[3] + self._beta * cmd[1]) / t)

    def command_for_held(self, st, held) -> tuple:
        """The inverse of held_rates: the (p, q) commands whose hold tilts as far as the constant rates `held`."""
        t, m = self.hold_s, self.rate_max
        out = ((held[0] * t - self._g * st[1]) / self._beta, (held[1] * t - self._g * st[3]) / self._beta)
        return tuple(m if v > m else -m if v < -m else v for v in out)

    def as_dict(self) -> dict:
        return {"rate_inversion_k_w_1_s": self.k_w, "rate_inversion_link_limited_ticks": self.n_link_limited,
                "rate_inversion_freeze_limited_ticks": self.n_freeze_limited}
