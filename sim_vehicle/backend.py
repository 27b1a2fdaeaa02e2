"""The physics backend seam: which plant sim_vehicle flies (`sim-vehicle --physics paper|rotorpy`).

A backend is the object at `Vehicle.physics`. Personalities, telemetry, modes, lockstep and real time use only
this interface, so they work unchanged on either plant:

    airframe, c           the vehicle as an Airframe / its Coefficients: mass, weight, thrust_max (hover throttle
                          = weight / thrust_max, reported as MPC_THR_HOVER / MOT_THST_HOVER), omega_max, limits
    step_s                the step [s]; step() advances one step with the command held
    set_rotor_command(c)  rotor speeds [rad/s] x4, or (own_inner_loop backends only) a
                          quadlink.control.protocol BodyWrench / ThrustAttitude / ThrustRates, paper frame
    own_inner_loop        False: modes tracks attitude/rate setpoints with the SMC and sends rotor speeds;
                          True: modes sends the wrench / thrust+attitude / thrust+rates and the backend's own
                          controllers track them
    x                     the state after the last step, paper frame, quadlink.core.model order
                          (quadlink.core.state.VehicleState.from_model(x) gives the typed view)
    w, thrust_N, omega_rel, on_ground, landed, crashed, accel_paper, specific_force_body_flu(), noisy(),
    wind_ned, gust_std, noise, reset_on_ground(x, y, psi), set_airframe(af)

    backend     physics                                                      step
    paper       sim_vehicle.physics.Physics: the paper's model (RK4),         1 kHz (Config.physics_hz)
                motor lag, wind, ground
    rotorpy     sim_vehicle.physics_rotorpy.RotorPyPhysics: RotorPy's        --rotorpy-hz (1 kHz); RotorPy holds
                Multirotor (solve_ivp) and its low-level controllers          its command (and controller output)
                                                                              over a step
"""
from __future__ import annotations

import math

from quadlink.core.params import Airframe, load_airframe

BACKENDS = ("paper", "rotorpy")


def check(name: str) -> str:
    if name not in BACKENDS:
        raise ValueError(f"--physics must be one of {', '.join(BACKENDS)}, got {name!r}")
    return name


def physics_hz(cfg) -> float:
    """The physics step rate of `cfg`: Config.physics_hz (1 kHz) for the paper plant, Config.rotorpy_hz
    (--rotorpy-hz, default 1 kHz) for RotorPy. RotorPy holds its low-level controller's output over one step, so
    its step is its inner-loop rate: at 4 ms (250 Hz) the attitude loops of its vehicles with 50 ms motors
    (px4_sihsim_quadx, crazyfliebrushless) limit-cycle and lose lift; at 1 ms they converge; the hummingbird
    (5 ms motors) flies the same at 250 Hz for a quarter of the CPU (docs/sim_vehicle.md, RotorPy)."""
    return cfg.rotorpy_hz if check(cfg.physics) == "rotorpy" else cfg.physics_hz


def default_airframe(cfg) -> Airframe:
    """The airframe a backend flies when none is given: the bundled OS4, or the RotorPy vehicle's own."""
    if check(cfg.physics) == "rotorpy":
        from sim_vehicle.physics_rotorpy import airframe_from_rotorpy, quad_params
        return airframe_from_rotorpy(cfg.rotorpy_vehicle, quad_params(cfg.rotorpy_vehicle, cfg.rotorpy_params))
    return load_airframe()


def make_physics(cfg, airframe: Airframe, step_s: float):
    if check(cfg.physics) == "rotorpy":
        from sim_vehicle.physics_rotorpy import RotorPyPhysics
        return RotorPyPhysics(airframe, step_s, cfg.seed, vehicle=cfg.rotorpy_vehicle, overrides=cfg.rotorpy_params)
    from sim_vehicle.physics import Physics
    return Physics(airframe, step_s, cfg.seed)


def parse_rotorpy_params(items) -> tuple:
    """--rotorpy-param NAME=VALUE items -> ((name, value), ...); ValueError names the bad item."""
    out = []
    for item in items or ():
        name, sep, val = item.partition("=")
        try:
            out.append((name, float(val)))
        except ValueError:
            sep = ""
        if not sep or not name:
            raise ValueError(f"--rotorpy-param must be NAME=NUMBER, got {item!r}")
    return tuple(out)


ROTORPY_HZ_DEFAULT = 1000.0


def validate(physics: str, rotorpy_vehicle: str, airframe_file: str | None, rotorpy_params=(),
             rotorpy_hz: float = ROTORPY_HZ_DEFAULT, rate_hz: float = 250.0) -> None:
    """Command-line check: ValueError with a one-line message naming the bad value."""
    check(physics)
    if physics != "rotorpy":
        if rotorpy_params:
            raise ValueError("--rotorpy-param needs --physics rotorpy")
        if rotorpy_hz != ROTORPY_HZ_DEFAULT:
            raise ValueError("--rotorpy-hz needs --physics rotorpy")
        return
    if not (math.isfinite(rotorpy_hz) and rate_hz <= rotorpy_hz <= 1000.0):
        raise ValueError(f"--rotorpy-hz must be in --rate-hz ({rate_hz:g})..1000, got {rotorpy_hz:g}")
    if airframe_file:
        raise ValueError(f"--airframe {airframe_file!r} is for --physics paper: a RotorPy vehicle brings its own "
                         "parameters (--rotorpy-vehicle NAME; change them with --param SIM_*)")
    from sim_vehicle.physics_rotorpy import RotorPyMissing, quad_params
    try:
        quad_params(rotorpy_vehicle, rotorpy_params)
    except RotorPyMissing as e:
        raise ValueError(str(e)) from None
