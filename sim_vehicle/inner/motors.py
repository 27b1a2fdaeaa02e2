"""Thrust curves of the autopilots' outputs, and the plant's ESC + motor behind them.

Per rotor, in fractions of the rotor's maximum thrust f_max = b w_max^2 (quadlink.core.params.Airframe):

    plant (SIM_MOT_FAC = k, SIM_MOT_TC = tau):  steady thrust  f/f_max = (1 - k) c + k c^2  for ESC command c in
        [0, 1]; the rotor speed follows w_ss = w_max sqrt(f/f_max) with a first-order lag tau (exact
        discretisation). k = 1 would be an ESC linear in rotor speed, k = 0 one linear in thrust.
    PX4 output (mixer_module, THR_MDL_FAC = fac):  PX4 models its motors as thrust = (1 - fac) u + fac u^2 and
        outputs u = px4_thrust_inverse(thrust demand), so the allocator's thrust is linear in force when fac
        matches the motor.
    ArduPilot output (AP_MotorsMulticopter::thrust_to_actuator, MOT_THST_EXPO = e, MOT_SPIN_MIN/MAX):
        actuator = spin_min + (spin_max - spin_min) * ((e - 1) + sqrt((1 - e)^2 + 4 e thrust)) / (2 e);
        the ESC command is the actuator value (fraction of the PWM range).
One motor, one lag: the time constant is the airframe's own `motor_tau_s` (SIM_MOT_TAU) when it gives one (> 0),
else SIM_MOT_TC (plant_motor_tau_s); sim_vehicle.physics then applies no lag of its own while the inner loop flies.
"""
from __future__ import annotations

import math


def _clip01(v):
    return 0.0 if not v > 0.0 else 1.0 if v > 1.0 else v


def quadratic_thrust(c: float, k: float) -> float:
    """(1 - k) c + k c^2: PX4's thrust model (k = THR_MDL_FAC) and the plant's curve (k = SIM_MOT_FAC)."""
    return (1.0 - k) * c + k * c * c


def quadratic_thrust_inverse(t: float, k: float) -> float:
    """The c in [0, 1] with quadratic_thrust(c, k) = t (PX4 mixer_module's THR_MDL_FAC inversion)."""
    t = _clip01(t)
    if k <= 1e-6:
        return t
    a = (1.0 - k) / (2.0 * k)
    return _clip01(-a + math.sqrt(a * a + t / k))


def ap_thrust_to_actuator(thrust: float, expo: float, spin_min: float, spin_max: float) -> float:
    """AP_MotorsMulticopter::thrust_to_actuator with no battery scaling (lift_max = 1)."""
    thrust = _clip01(thrust)
    e = max(-1.0, min(1.0, expo))
    if abs(e) < 1e-6:
        ratio = thrust
    else:
        ratio = _clip01(((e - 1.0) + math.sqrt(max(0.0, (1.0 - e) ** 2 + 4.0 * e * thrust))) / (2.0 * e))
    return spin_min + (spin_max - spin_min) * ratio


def ap_actuator_to_thrust(actuator: float, expo: float, spin_min: float, spin_max: float) -> float:
    """Inverse of ap_thrust_to_actuator (AP_MotorsMulticopter::actuator_to_thrust): ArduPilot's own model."""
    r = _clip01((actuator - spin_min) / max(spin_max - spin_min, 1e-6))
    e = max(-1.0, min(1.0, expo))
    return (1.0 - e) * r + e * r * r


def plant_motor_tau_s(airframe_motor_tau_s: float, sim_mot_tc_s: float) -> float:
    """The rotor-speed time constant of the plant behind an inner loop: the vehicle's own motors (the airframe's
    motor_tau_s) when the airframe states them (> 0), else the simulator's default SIM_MOT_TC -- never both in
    series (as PX4 SIH's single SIH_T_TAU, or a Gazebo model's motor time constant)."""
    return airframe_motor_tau_s if airframe_motor_tau_s > 0.0 else sim_mot_tc_s


class PlantMotors:
    """Four ESC + motor + propeller units: command c in [0, 1] -> rotor speed [rad/s] with a first-order lag."""

    def __init__(self, omega_max_rad_s: float, fac: float, tau_s: float, step_s: float):
        self.omega_max = omega_max_rad_s
        self.fac = fac
        self.tau_s = tau_s
        self._lag = 1.0 - math.exp(-step_s / tau_s) if tau_s > 0.0 else 1.0
        self.w = [0.0] * 4
        self._last_commands = None
        self._targets = [0.0] * 4

    def start(self, w_now) -> None:
        """Continue from the rotor speeds the vehicle has now (no jump when the inner loop takes over)."""
        self.w = [float(v) for v in w_now]

    def steady_speed(self, c: float) -> float:
        return self.omega_max * math.sqrt(quadratic_thrust(_clip01(c), self.fac))

    def step(self, commands) -> list:
        if commands is not self._last_commands:          # the steady speeds change only with the commands
            self._last_commands = commands
            self._targets = [self.steady_speed(c) for c in commands]
        lag, w, tgt = self._lag, self.w, self._targets
        for i in range(4):
            w[i] += lag * (tgt[i] - w[i])
        return list(w)


def hover_throttle(chain, plant_fac: float, hover_fraction: float) -> float:
    """The collective thrust demand t in [0, 1] at which `chain(t)` (demand -> ESC command) makes every rotor
    give hover_fraction = weight / thrust_max of its maximum thrust (bisection; the chains are monotone)."""
    lo, hi = 0.0, 1.0
    if quadratic_thrust(chain(1.0), plant_fac) < hover_fraction:
        return 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if quadratic_thrust(chain(mid), plant_fac) < hover_fraction:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
