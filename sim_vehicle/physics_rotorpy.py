"""RotorPy as sim_vehicle's physics: `sim-vehicle --physics rotorpy [--rotorpy-vehicle NAME]`.

What comes from RotorPy (https://github.com/spencerfolk/rotorpy, `pip install quadlink[rotorpy]`), unchanged:
its `Multirotor` -- rigid-body dynamics, aerodynamics (parasitic drag, rotor drag / H-force, induced inflow,
translational lift), first-order motor model with speed limits, ground contact, its integrator (scipy
`solve_ivp`) -- and its low-level controllers, picked per command by RotorPy's control abstraction:

    command from sim_vehicle.modes                 RotorPy control abstraction
    rotor speeds (disarmed 0, armed idle)          cmd_motor_speeds
    BodyWrench (the onboard SMC, actuator output)  cmd_ctbm   (RotorPy's allocator TM_to_f)
    ThrustAttitude (SET_ATTITUDE_TARGET attitude)  cmd_ctatt  (RotorPy's attitude PD: kp_att, kd_att)
    ThrustRates (SET_ATTITUDE_TARGET body rates)   cmd_ctbr   (RotorPy's rate P: k_w)

What comes from us: the frame conversion (quadlink.core.frames: RotorPy is world ENU, body FLU; the paper
frame is NWU/FLU), the Airframe derived from the RotorPy vehicle's parameters (so hover throttle, thrust
scaling, limits and the onboard SMC all describe the vehicle actually flown), landed detection, wind and
gusts (as the paper physics), the crash guard, and everything MAVLink.

RotorPy's step holds its command (and so its low-level controller's output) for one step, so the physics
step (1 ms, Config.physics_hz) is the rate of RotorPy's inner loop; the command from sim_vehicle.modes is held
over the control period (1 / --rate-hz) as on the paper physics.
"""
from __future__ import annotations

import importlib
import logging
import math
import pkgutil
from typing import Any

from quadlink.control.protocol import BodyWrench, ThrustAttitude, ThrustRates
from quadlink.core.frames import (enu_from_paper, enu_xyzw_from_paper_quat, euler_to_quat, paper_state_from_rotorpy,
                                  rotorpy_from_paper_state)
from quadlink.core.model import PSI, X, Y, Z, hover_state
from quadlink.core.params import Airframe

from sim_vehicle.physics import MAX_POS, MAX_RATE, Physics

log = logging.getLogger(__name__)

DEFAULT_VEHICLE = "hummingbird"          # RotorPy's own default (Multirotor imports hummingbird_params)
GRAVITY_M_S2 = 9.81                      # RotorPy's Multirotor.g (fixed in its source)
GROUND_Z_M = 0.001                       # RotorPy's Multirotor._on_ground: z <= 1 mm is on the ground
_VECTOR = {BodyWrench: "torque_N_m", ThrustAttitude: "attitude_rad", ThrustRates: "rates_rad_s"}


class RotorPyMissing(ImportError):
    """rotorpy is not installed; str() says how to install it."""


def _import_rotorpy():
    try:
        import numpy
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as e:
        raise RotorPyMissing(f"--physics rotorpy needs RotorPy: pip install 'quadlink[rotorpy]' ({e})") from None
    return numpy, Multirotor


def available_vehicles() -> tuple[str, ...]:
    """The vehicle parameter sets the installed RotorPy ships (rotorpy/vehicles/<NAME>_params.py)."""
    try:
        import rotorpy.vehicles as pkg
    except ImportError:
        return ()
    return tuple(sorted(m.name[:-len("_params")] for m in pkgutil.iter_modules(pkg.__path__)
                        if m.name.endswith("_params")))


# Multirotor's optional parameters (read with .get and a default in its __init__); motor_noise_std is left out
# (RotorPy draws it from numpy's global, unseeded generator: runs would stop being reproducible)
OPTIONAL_PARAMS = ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap", "k_w", "k_v", "kp_att", "kd_att",
                   "ground_friction_beta")


def quad_params(name: str, overrides=()) -> dict:
    """RotorPy's parameter dict of vehicle `name` (a copy), with `overrides` ((key, value), ...) applied.

    Overridable: the vehicle's numeric parameters and Multirotor's optional ones (OPTIONAL_PARAMS), e.g. the
    low-level gains k_w (rate P, cmd_ctbr), kp_att / kd_att (attitude PD, cmd_ctatt); values finite and >= 0."""
    _import_rotorpy()
    names = available_vehicles()
    if name not in names:
        raise ValueError(f"--rotorpy-vehicle must be one of {', '.join(names)}, got {name!r}")
    qp = dict(importlib.import_module(f"rotorpy.vehicles.{name}_params").quad_params)
    keys = sorted({k for k, v in qp.items() if isinstance(v, (int, float)) and k not in ("num_rotors",
                   "motor_noise_std")} | set(OPTIONAL_PARAMS))
    for key, value in overrides:
        if key not in keys:
            raise ValueError(f"--rotorpy-param: {key!r} is not a RotorPy parameter of {name} ({', '.join(keys)})")
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
            raise ValueError(f"--rotorpy-param {key} must be a finite number >= 0, got {value!r}")
        qp[key] = float(value)
    return qp


def _arm_length_m(qp: dict) -> float:
    pos = list(qp["rotor_pos"].values())
    return sum(math.sqrt(sum(float(c) * float(c) for c in p[:2])) for p in pos) / len(pos)


def airframe_from_rotorpy(name: str, qp: dict | None = None) -> Airframe:
    """The RotorPy vehicle as an Airframe (hover throttle, thrust_max, limits and the onboard SMC use it).

    RotorPy has no rotor gyroscopic torque (Jr = 0) and its own quadratic aerodynamic drag (linear drag 0)."""
    qp = qp if qp is not None else quad_params(name)
    if int(qp["num_rotors"]) != 4:
        raise ValueError(f"--rotorpy-vehicle {name}: only quadrotors are supported, it has {qp['num_rotors']} rotors")
    return Airframe(mass_kg=float(qp["mass"]), arm_length_m=_arm_length_m(qp), ixx_kg_m2=float(qp["Ixx"]),
                    iyy_kg_m2=float(qp["Iyy"]), izz_kg_m2=float(qp["Izz"]), rotor_inertia_kg_m2=0.0,
                    thrust_coeff_N_s2=float(qp["k_eta"]), drag_coeff_N_m_s2=float(qp["k_m"]),
                    gravity_m_s2=GRAVITY_M_S2, omega_max_rad_s=float(qp["rotor_speed_max"]),
                    motor_tau_s=float(qp["tau_m"]), linear_drag_N_s_m=0.0, name=f"rotorpy-{name}")


class RotorPyPhysics(Physics):
    """sim_vehicle's physics interface (sim_vehicle.backend) with RotorPy's Multirotor inside.

    `x` is the paper-frame state (quadlink.core.model order) converted from RotorPy's after every step; `w` the
    rotor speeds in RotorPy's rotor order (ACTUATOR_OUTPUT_STATUS shows them as they are)."""

    own_inner_loop = True          # attitude/rate setpoints go to RotorPy's controllers, not to our SMC
    records_history = True         # step() fills `history` as Physics does (sim_vehicle.estimator, --latency-ms)

    def __init__(self, airframe: Airframe, step_s: float, seed: int = 0, vehicle: str = DEFAULT_VEHICLE,
                 aero: bool = True, overrides=()):
        self.np, self._Multirotor = _import_rotorpy()
        self.vehicle_name = vehicle
        self.base_params = quad_params(vehicle, overrides)
        self.aero = aero
        self.mr: Any = None                     # rotorpy.vehicles.multirotor.Multirotor
        self._s: Any = None                     # RotorPy's state dict
        self._cmd: Any = (0.0, 0.0, 0.0, 0.0)   # rotor speeds or a protocol Command, held over a step
        self._lift_m = 0.0                      # the climb RotorPy's ground clamp dropped (_carry_lift_off)
        super().__init__(airframe, step_s, seed)
        self.reset_on_ground(0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ parameters
    def set_airframe(self, af: Airframe, drag_N_s_m: float | None = None) -> None:
        """(Re)build RotorPy's Multirotor from the vehicle's parameters with `af`'s values (PARAM_SET of SIM_*)."""
        from quadlink.core.model import coefficients
        np = self.np
        self.airframe = af
        self.c = coefficients(af)
        self.motor_tau_s = af.motor_tau_s
        self._lag = 1.0
        qp = dict(self.base_params)
        scale = af.arm_length_m / _arm_length_m(qp)
        qp.update(mass=af.mass_kg, Ixx=af.ixx_kg_m2, Iyy=af.iyy_kg_m2, Izz=af.izz_kg_m2, k_eta=af.thrust_coeff_N_s2,
                  k_m=af.drag_coeff_N_m_s2, rotor_speed_max=af.omega_max_rad_s, tau_m=max(af.motor_tau_s, 1e-4),
                  rotor_pos={k: scale * np.asarray(v, dtype=float) for k, v in qp["rotor_pos"].items()})
        if abs(af.gravity_m_s2 - GRAVITY_M_S2) > 1e-9 or af.rotor_inertia_kg_m2 or af.linear_drag_N_s_m:
            log.warning("RotorPy uses g = %g m/s^2, no rotor inertia and its own drag: SIM_GRAV/JR/DRAG ignored",
                        GRAVITY_M_S2)
        # RotorPy's integrator and method (solve_ivp RK45, its default); first_step = the step only skips
        # solve_ivp's initial step-size guess (2 of 8 derivative evaluations per step; same result to 1e-10)
        self.mr = self._Multirotor(qp, initial_state=self._s or self._rest_state(0.0, 0.0, 0.0),
                                   control_abstraction="cmd_motor_speeds", aero=self.aero, enable_ground=True,
                                   integrator_kwargs={"method": "RK45", "first_step": self.step_s})
        self.quad_params = qp

    def _rest_state(self, x_m, y_m, psi_rad):
        np = self.np
        q = enu_xyzw_from_paper_quat(euler_to_quat(0.0, 0.0, psi_rad))
        return {"x": np.array(enu_from_paper((x_m, y_m, 0.0)), dtype=float), "v": np.zeros(3),
                "q": np.array(q, dtype=float), "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.zeros(4)}

    def reset_on_ground(self, x_m: float, y_m: float, psi_rad: float) -> None:
        ok = all(math.isfinite(v) and abs(v) < MAX_POS for v in (x_m, y_m, psi_rad))
        x_m, y_m, psi_rad = (x_m, y_m, psi_rad) if ok else (0.0, 0.0, 0.0)
        super().reset_on_ground(x_m, y_m, psi_rad)
        if self.mr is None:                  # during Physics.__init__, before set_airframe built RotorPy
            return
        self._s = self._rest_state(x_m, y_m, psi_rad)
        self._cmd = (0.0, 0.0, 0.0, 0.0)
        self._lift_m = 0.0
        self.x = hover_state(0.0, x_m, y_m, psi_rad)

    def set_state(self, x, rotor_speeds_rad_s=(0.0, 0.0, 0.0, 0.0)) -> None:
        """Put RotorPy's vehicle at paper-frame state `x` (12, model order) with these rotor speeds."""
        np = self.np
        pos, vel, q, rates = rotorpy_from_paper_state(x)
        self._s = {"x": np.array(pos, dtype=float), "v": np.array(vel, dtype=float), "q": np.array(q, dtype=float),
                   "w": np.array(rates, dtype=float), "wind": np.zeros(3),
                   "rotor_speeds": np.array(rotor_speeds_rad_s, dtype=float)}
        self.w = [float(v) for v in rotor_speeds_rad_s]
        self.x = paper_state_from_rotorpy(self._s["x"], self._s["v"], self._s["q"], self._s["w"])
        self.on_ground = bool(self.mr._on_ground(self._s))
        self.landed = False
        self._still_s = 0.0

    def low_level_gains(self) -> dict:
        """The gains RotorPy's controllers run with (after --rotorpy-param and Multirotor's own defaults): attitude
        PD kp_att [1/s^2], kd_att [1/s] (cmd_ctatt), rate P k_w [1/s] (cmd_ctbr). Reported as RPY_KP_ATT, RPY_KD_ATT,
        RPY_K_W (sim_vehicle.params.ROTORPY_PARAMS) so quadlink models this inner loop, not an autopilot's."""
        mr = self.mr
        return {"kp_att": float(mr.kp_att), "kd_att": float(mr.kd_att), "k_w": float(mr.k_w)}

    def rotorpy_state(self) -> dict:
        """RotorPy's own state dict (ENU / FLU, quaternion x, y, z, w), a copy."""
        return {k: v.copy() for k, v in self._s.items()}

    # ------------------------------------------------------------------ commands
    @property
    def omega_rel(self) -> float:
        return 0.0                           # RotorPy models no rotor gyroscopic torque

    def set_rotor_command(self, cmd) -> None:
        """Rotor speeds [rad/s] x4 (RotorPy's order), or a BodyWrench / ThrustAttitude / ThrustRates (paper frame)."""
        if isinstance(cmd, (BodyWrench, ThrustAttitude, ThrustRates)):
            vec = getattr(cmd, _VECTOR[type(cmd)])
            finite = all(math.isfinite(v) for v in (cmd.thrust_N, *vec))
            self._cmd = cmd if finite else (0.0, 0.0, 0.0, 0.0)     # never hand NaN to the integrator
            return
        wm = self.c.omega_max_rad_s
        self._cmd = tuple(0.0 if not (v == v) else (0.0 if v < 0.0 else wm if v > wm else float(v)) for v in cmd)
        self.w_cmd = list(self._cmd)

    def _control(self):
        """The RotorPy control dict and abstraction for the held command (frames converted here only)."""
        np, cmd = self.np, self._cmd
        if isinstance(cmd, tuple):
            return "cmd_motor_speeds", {"cmd_motor_speeds": np.array(cmd, dtype=float)}
        thrust = max(0.0, float(cmd.thrust_N))
        if isinstance(cmd, BodyWrench):          # body FLU torques: RotorPy's body frame too
            return "cmd_ctbm", {"cmd_thrust": thrust, "cmd_moment": np.array(cmd.torque_N_m, dtype=float)}
        if isinstance(cmd, ThrustAttitude):
            q = enu_xyzw_from_paper_quat(euler_to_quat(*cmd.attitude_rad))
            return "cmd_ctatt", {"cmd_thrust": thrust, "cmd_q": np.array(q, dtype=float)}
        return "cmd_ctbr", {"cmd_thrust": thrust, "cmd_w": np.array(cmd.rates_rad_s, dtype=float)}

    # ------------------------------------------------------------------ one step
    def _carry_lift_off(self, s, h: float) -> None:
        """RotorPy's ground contact (Multirotor.step: `_on_ground` is z <= 1 mm, then `_handle_vehicle_on_ground`
        sets z = 0 and keeps an upward v_z) pins a climbing vehicle to z = 0 until one step moves it more than
        1 mm: at our 1 ms step that is v_z > 1 m/s (measured: 0.55 s on the ground at 1.3 g, v_z growing to
        1 m/s while z stayed 0), at RotorPy's usual 10 ms step v_z > 0.1 m/s. The climb it drops is carried
        here and handed back once it is above that 1 mm, so a vehicle with thrust above its weight leaves the
        ground as z = a t^2 / 2 (tests/test_rotorpy_vehicle.py), whatever the step; on the ground otherwise
        nothing changes (z = 0, flat, still)."""
        if not self.mr._enable_ground or s["x"][2] != 0.0 or s["v"][2] <= 0.0:
            self._lift_m = 0.0
            return
        self._lift_m += float(s["v"][2]) * h
        if self._lift_m > GROUND_Z_M:
            s["x"][2] = self._lift_m
            self._lift_m = 0.0

    def step(self) -> None:
        h, np = self.step_s, self.np
        s0 = self._s
        x0 = self.x
        vx0, vy0, vz0 = x0[9], x0[11], x0[7]
        if self.gust_std > 0.0 or self.wind_ned != (0.0, 0.0, 0.0):
            s0["wind"] = np.array(enu_from_paper(self._wind_paper()), dtype=float)
        else:
            s0["wind"] = np.zeros(3)
        abstraction, control = self._control()
        self.mr.control_abstraction = abstraction
        s = self.mr.step(s0, control, h)
        self.t += h
        self._carry_lift_off(s, h)
        x = paper_state_from_rotorpy(s["x"], s["v"], s["q"], s["w"])
        if not (all(math.isfinite(v) for v in x) and max(abs(x[1]), abs(x[3]), abs(x[5])) < MAX_RATE
                and max(abs(x[X]), abs(x[Y]), abs(x[Z])) < MAX_POS):
            self.crashed = True
            self.reset_on_ground(x0[X], x0[Y], x0[PSI])
            return
        self._s = s
        self.w = [float(v) for v in s["rotor_speeds"]]
        self.on_ground = bool(self.mr._on_ground(s))          # RotorPy's own ground test (z <= 1 mm)
        if self.on_ground and abs(x[7]) < 0.05 and abs(x[9]) < 0.2 and abs(x[11]) < 0.2:
            self._still_s += h
        else:
            self._still_s = 0.0
        self.landed = self._still_s >= self.landed_after_s
        self.accel_paper = ((x[9] - vx0) / h, (x[11] - vy0) / h, (x[7] - vz0) / h)
        self.x = x
        if self.history is not None:
            self.history.append((int(round(self.t * 1e6)), tuple(x), self.accel_paper))
