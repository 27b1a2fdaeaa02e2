"""The autopilots' own inner loops between quadlink's setpoints and the rotors (`sim-vehicle --inner-loop`).

    ThrustAttitude / ThrustRates (paper frame, thrust [N])          <- sim_vehicle.modes (offboard setpoints)
      -> InnerLoop.set_command: NED quaternion / FRD rates (quadlink.core.frames), thrust / thrust_max (0..1)
      -> PX4Inner (sim_vehicle.inner.px4) or ArduPilotInner (sim_vehicle.inner.ardupilot): ESC commands 0..1
      -> PlantMotors (sim_vehicle.inner.motors): rotor speeds with the motor lag -> Physics
Runs at RATE_HZ = 500 Hz (every second physics step at 1 kHz; PX4's rate loop runs on each gyro sample, 400 Hz
by default (IMU_GYRO_RATEMAX), ArduCopter at SCHED_LOOP_RATE 400 Hz), holding its ESC commands in between; the
motors are integrated every physics step. It sees the true attitude and body rates (the autopilot's attitude
estimate is taken as exact). Parameters: sim_vehicle.inner.params.
"""
from __future__ import annotations

from quadlink.control.protocol import ThrustAttitude, ThrustRates
from quadlink.core.frames import euler_to_quat, flip_euler, flip_vec
from quadlink.core.model import P, PHI, PSI, Q, R, THETA

from sim_vehicle.inner.ardupilot import ArduPilotInner
from sim_vehicle.inner.motors import PlantMotors, hover_throttle, plant_motor_tau_s
from sim_vehicle.inner.params import AIRFRAME_VALUES, AP_ROWS, PLANT_ROWS, PX4_ROWS
from sim_vehicle.inner.px4 import PX4Inner

RATE_HZ = 500.0
INNER_LOOPS = ("autopilot", "paper")        # --inner-loop: the personality's own, or the paper's SMC twin
_CLASSES = {"px4": PX4Inner, "ardupilot": ArduPilotInner}


def measured(x):
    """(attitude quaternion body->NED, body rates FRD [rad/s]) of a paper-frame state."""
    return euler_to_quat(*flip_euler(x[PHI], x[THETA], x[PSI])), flip_vec((x[P], x[Q], x[R]))


def make_controller(autopilot: str, dt_s: float):
    try:
        return _CLASSES[autopilot](dt_s)
    except KeyError:
        raise ValueError(f"no inner loop for autopilot {autopilot!r} (one of {', '.join(_CLASSES)})") from None


def hover_for(autopilot: str, airframe, g) -> float:
    """Collective thrust demand (0..1) that hovers the airframe through this autopilot's output chain and the
    plant motors: what MPC_THR_HOVER / MOT_THST_HOVER report (PX4's hover-thrust estimator / ArduPilot's
    MOT_HOVER_LEARN converge there)."""
    ctl = make_controller(autopilot, 0.001)
    ctl.configure(g)
    return hover_throttle(ctl.output_chain, g("sim_mot_fac"), airframe.hover_throttle)


class InnerLoop:
    """One personality's inner loop + the plant motors, attached to sim_vehicle.physics.Physics."""

    def __init__(self, autopilot: str, step_s: float, rate_hz: float = RATE_HZ):
        self.autopilot = autopilot
        self.every = max(1, int(round(1.0 / (rate_hz * step_s))))     # physics steps per controller step
        self.ctl = make_controller(autopilot, step_s * self.every)
        self.step_s = step_s
        self._k = 0
        self._commands = [0.0] * 4
        self.motors = PlantMotors(1.0, 0.5, 0.02, step_s)
        self.active = False
        self.target = ("attitude", (1.0, 0.0, 0.0, 0.0))
        self.thrust = 0.0
        self.thrust_max_N = 1.0
        self.hover = 0.5

    def configure(self, g, airframe) -> None:
        """(Re)read every gain: g(key) is the parameter value (sim_vehicle.inner.params key)."""
        self.ctl.configure(g)
        w = list(self.motors.w)
        tau_s = plant_motor_tau_s(airframe.motor_tau_s, g("sim_mot_tc"))     # one motor lag (motors.py)
        self.motors = PlantMotors(airframe.omega_max_rad_s, g("sim_mot_fac"), tau_s, self.step_s)
        self.motors.w = w
        self.thrust_max_N = airframe.thrust_max_N
        self.hover = hover_throttle(self.ctl.output_chain, g("sim_mot_fac"), airframe.hover_throttle)
        self.ctl.hover = self.hover
        idle = self.ctl.armed_idle_output          # the autopilot's armed idle output, None: the vehicle's own
        self.idle_rotor_speed_rad_s = None if idle is None else self.motors.steady_speed(idle)

    def set_command(self, cmd, physics) -> None:
        if isinstance(cmd, ThrustAttitude):
            self.target = ("attitude", euler_to_quat(*flip_euler(*cmd.attitude_rad)))
        elif isinstance(cmd, ThrustRates):
            self.target = ("rates", flip_vec(cmd.rates_rad_s))
        else:
            raise TypeError(f"inner loop command must be ThrustAttitude or ThrustRates, got {type(cmd).__name__}")
        t = cmd.thrust_N / self.thrust_max_N
        self.thrust = 0.0 if not t > 0.0 else 1.0 if t > 1.0 else t
        if not self.active:
            q, gyro = measured(physics.x)
            self.ctl.start(q, gyro)
            self.motors.start(physics.w)
            self.active = True
            self._k = 0

    def step(self, physics) -> list:
        """Rotor speed commands [rad/s] for the next physics step."""
        if self._k % self.every == 0:
            q, gyro = measured(physics.x)
            self._commands = self.ctl.step(q, gyro, self.target, self.thrust, physics.landed)
        self._k += 1
        return self.motors.step(self._commands)


def param_rows(autopilot_attr: str):
    """(key, px4 name, ap name, integer?, default, min, max, unit, doc) for sim_vehicle.params."""
    out = [(k, n, None, *rest) for k, n, *rest in PX4_ROWS]
    out += [(k, None, n, *rest) for k, n, *rest in AP_ROWS]
    out += [(k, n, n, *rest) for k, n, *rest in PLANT_ROWS]
    return out


def airframe_values(airframe_name: str) -> dict:
    return dict(AIRFRAME_VALUES.get(airframe_name, {}))


def attach(vehicle):
    """Give the vehicle its personality's inner loop (unless --inner-loop paper or the backend has its own)."""
    cfg, ph = vehicle.cfg, vehicle.physics
    kin = getattr(cfg, "kinematics", None)      # None: rigid under an autopilot inner loop, else the paper's
    if getattr(cfg, "inner_loop", "autopilot") == "paper" or ph.own_inner_loop or not hasattr(ph, "attach_inner"):
        if kin is not None and hasattr(ph, "set_kinematics"):
            ph.set_kinematics(kin)
        return None
    name = vehicle.pers.name
    if name not in _CLASSES:       # an autopilot profile without a model of its inner loop: the paper's SMC flies
        if kin is not None:        # its attitude/rate setpoints (as --inner-loop paper; docs/sim_vehicle.md)
            ph.set_kinematics(kin)
        return None
    loop = InnerLoop(name, ph.step_s)
    loop.configure(vehicle.params.inner_getter(), vehicle.params.airframe)
    if kin is not None:                         # --kinematics: the plant's, whoever flies
        ph.set_kinematics(kin)
    ph.attach_inner(loop, kin or "rigid")
    vehicle.params.set_hover_model(lambda t: hover_for(name, t.airframe, t.inner_getter()))
    return loop


def reconfigure(vehicle) -> None:
    """After a PARAM_SET of an inner-loop or airframe parameter: re-read the gains (state kept)."""
    loop = getattr(vehicle.physics, "inner", None)
    if loop is not None:
        loop.configure(vehicle.params.inner_getter(), vehicle.params.airframe)
