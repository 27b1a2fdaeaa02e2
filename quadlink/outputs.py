"""The output registry: each way `quadlink fly` can command a vehicle, in one place.

    output    controller stage  message                          thrust scaling
    attitude  "attitude"        SET_ATTITUDE_TARGET (82), mask 7    thrust = clip(U1 / T_max), T_max = m g / hover
    rates     "rates"           SET_ATTITUDE_TARGET (82), mask 128  same
    actuator  "wrench"          SET_ACTUATOR_CONTROL_TARGET (139)  torques: core.actuator.normalize; throttle
                                                               = U1 / T_max, T_max = the airframe's or m g / --hover-throttle

Per output: `refusal(vehicle)` (which autopilots / versions act on it; a one-line reason or None), `stage` (which
Command the controller returns: quadlink.control.protocol ThrustAttitude / ThrustRates / BodyWrench), `encode`
(Command -> the MAVLink message, client side) and `decode` (the message -> Command, vehicle side: sim_vehicle's
setpoints.py calls `decode_setpoint`). The hover thrust comes from the autopilot profile (quadlink.autopilots:
hover_thrust_param, thrust_refusal) when `hover_scaled`.

Wire facts (MAVLink common.xml; PX4 mavlink_receiver; ArduPilot GCS_MAVLink):
- SET_ATTITUDE_TARGET: type_mask 7 ignores the three body rates (ArduPilot rejects a partial set) so the
  quaternion is used; 128 ignores the attitude, q = identity (unit, so ArduPilot's unit check passes). Bits 32
  (THRUST_BODY_SET) and 64 (throttle ignore) are refused by the decoder. q rotates LOCAL_NED into BODY_FRD.
- SET_ACTUATOR_CONTROL_TARGET group 0: controls[0..3] = roll, pitch, yaw (FRD, -1..1), throttle (0..1),
  [4..7] = 0. Dropped by PX4 >= 1.14 (PX4-Autopilot PR #20837); never handled by ArduPilot Copter; capability
  bit 1024 (MAV_PROTOCOL_CAPABILITY_SET_ACTUATOR_TARGET) says a vehicle accepts it; the bundled sim_vehicle
  (quadlink.autopilots.SIM_VENDOR_ID / SIM_PRODUCT_ID) acts on it in every personality.
Frames: quadlink.core.frames does every sign flip (paper Euler -> NED, body FLU -> FRD).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from quadlink.control.protocol import BodyWrench, Command, ThrustAttitude, ThrustRates, wrench
from quadlink.core import actuator
from quadlink.core.frames import euler_to_quat, flip_euler, flip_quat, flip_vec, quat_to_euler
from quadlink.link import mavlink

TYPE_MASK_ATTITUDE = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                      | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                      | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)          # 7
TYPE_MASK_RATES = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE                      # 128
MASK_THROTTLE_IGNORE, MASK_THRUST_BODY = 64, 32
CAP_SET_ACTUATOR_TARGET = 1024                 # MAV_PROTOCOL_CAPABILITY_SET_ACTUATOR_TARGET (now RESERVED3)
CAP_SET_ATTITUDE_TARGET = mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET          # 64
MAX_ABS_RATE_RAD_S = 20.0
_OTHERS = "use --output attitude or --output rates"


class Rejected(ValueError):
    """A setpoint the vehicle does not act on; str() is the reason."""


def _clip01(v):
    return 0.0 if v < 0.0 else 1.0 if v > 1.0 else v


def _finite(*vals):
    isfinite = math.isfinite
    for v in vals:
        if not isfinite(v):
            return False
    return True


@dataclass(frozen=True)
class OutputSpec:
    name: str                       # --output value
    stage: str                      # Controller output: "attitude" | "rates" | "wrench"
    message: str                    # MAVLink message it travels in
    hover_scaled: bool              # thrust = U1 / T_max with T_max = m g / (the vehicle's hover thrust)
    refusal: Callable               # (detect.Vehicle) -> one-line reason or None
    new_message: Callable           # (mav, target_system, target_component) -> message object (refilled)
    fill: Callable                  # (msg, t_ms, Command, inv_thrust_max_1_N, airframe) -> thrust 0..1 sent
    decode: Callable                # (msg, airframe, thrust 0..1 | None) -> Command (vehicle side)


# ------------------------------------------------------------------------------ refusal rules
def _attitude_target_refusal(vehicle) -> str | None:
    """SET_ATTITUDE_TARGET: refused only if the vehicle says it does not take it."""
    caps = vehicle.capabilities
    if caps is not None and not vehicle.bundled_sim and not caps & CAP_SET_ATTITUDE_TARGET:
        return (f"--output attitude/rates: {vehicle.profile.label} does not advertise SET_ATTITUDE_TARGET "
                f"(AUTOPILOT_VERSION capability bit 64)")
    return None


def _actuator_refusal(vehicle) -> str | None:
    """SET_ACTUATOR_CONTROL_TARGET: the bundled vehicle, or an autopilot up to its actuator_max_version that
    advertises capability bit 1024."""
    if vehicle.bundled_sim:
        return None
    p = vehicle.profile
    newest = p.actuator_max_version
    if newest is None:
        return (f"--output actuator: {p.label} does not act on SET_ACTUATOR_CONTROL_TARGET "
                f"(only the bundled sim_vehicle and PX4 <= 1.13 do); {_OTHERS}")
    if vehicle.version is not None and tuple(vehicle.version[:2]) > tuple(newest):
        v = ".".join(map(str, vehicle.version))
        nxt = f"{newest[0]}.{newest[1] + 1}"
        return (f"--output actuator needs SET_ACTUATOR_CONTROL_TARGET, which {p.label} >= {nxt} drops silently "
                f"(this vehicle runs {p.label} {v}; PX4-Autopilot PR #20837). {_OTHERS.capitalize()}")
    if vehicle.capabilities is None:
        return ("--output actuator: the vehicle did not answer AUTOPILOT_VERSION, so it cannot be shown to "
                f"accept SET_ACTUATOR_CONTROL_TARGET; {_OTHERS}")
    if not vehicle.capabilities & CAP_SET_ACTUATOR_TARGET:
        return (f"--output actuator: this {p.label} does not advertise SET_ACTUATOR_CONTROL_TARGET "
                f"(AUTOPILOT_VERSION capability bit 1024); {_OTHERS}")
    return None


# ------------------------------------------------------------------------------ encoders (client side)
def _attitude_message(mav, ts, tc):
    return mav.set_attitude_target_encode(0, ts, tc, TYPE_MASK_ATTITUDE, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0)


def _rates_message(mav, ts, tc):
    return mav.set_attitude_target_encode(0, ts, tc, TYPE_MASK_RATES, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0)


def _actuator_message(mav, ts, tc):
    return mav.set_actuator_control_target_encode(0, 0, ts, tc, [0.0] * 8)


def _fill_attitude(m, t_ms, cmd: ThrustAttitude, inv_thrust_max, airframe):
    phi, theta, psi = cmd.attitude_rad
    if not _finite(phi, theta, psi, cmd.thrust_N):
        raise ValueError(f"non-finite attitude setpoint {(phi, theta, psi, cmd.thrust_N)!r}")
    m.time_boot_ms = t_ms & 0xFFFFFFFF
    m.q = list(euler_to_quat(*flip_euler(phi, theta, psi)))
    m.thrust = _clip01(cmd.thrust_N * inv_thrust_max)
    return m.thrust


def _fill_rates(m, t_ms, cmd: ThrustRates, inv_thrust_max, airframe):
    p, q, r = cmd.rates_rad_s
    if not _finite(p, q, r, cmd.thrust_N):
        raise ValueError(f"non-finite rates setpoint {(p, q, r, cmd.thrust_N)!r}")
    m.time_boot_ms = t_ms & 0xFFFFFFFF
    m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate = flip_vec((p, q, r))
    m.thrust = _clip01(cmd.thrust_N * inv_thrust_max)
    return m.thrust


def _fill_actuator(m, t_ms, cmd: BodyWrench, inv_thrust_max, airframe):
    u = (cmd.thrust_N, *cmd.torque_N_m)
    if not _finite(*u):
        raise ValueError(f"non-finite actuator setpoint {u!r}")
    m.time_usec = t_ms * 1000
    roll, pitch, yaw, _ = actuator.normalize(u, airframe)
    thr = _clip01(cmd.thrust_N * inv_thrust_max)       # 1 / T_max: the airframe's, or m g / --hover-throttle
    m.controls[0], m.controls[1], m.controls[2], m.controls[3] = roll, pitch, yaw, thr
    return thr


# ------------------------------------------------------------------------------ decoders (vehicle side)
def _decode_attitude(m, airframe, thrust) -> ThrustAttitude:
    q = tuple(m.q)
    if not _finite(*q):
        raise Rejected("quaternion not finite")
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > 1e-3:
        raise Rejected(f"quaternion not unit length (|q| = {norm:.4f})")
    t_N = actuator.normalized_to_thrust(max(0.0, thrust), airframe) if thrust is not None else math.nan
    return ThrustAttitude(t_N, quat_to_euler(flip_quat(q)))


def _decode_rates(m, airframe, thrust) -> ThrustRates:
    r = (m.body_roll_rate, m.body_pitch_rate, 0.0 if m.type_mask & 4 else m.body_yaw_rate)
    if not _finite(*r) or max(abs(v) for v in r) > MAX_ABS_RATE_RAD_S:
        raise Rejected("body rates not finite or beyond 20 rad/s")
    t_N = actuator.normalized_to_thrust(max(0.0, thrust), airframe) if thrust is not None else math.nan
    return ThrustRates(t_N, flip_vec(r))


def _decode_actuator(m, airframe, thrust) -> BodyWrench:
    if m.group_mlx != 0:
        raise Rejected(f"actuator group {m.group_mlx} not supported (only group 0)")
    try:
        u = actuator.denormalize(m.controls, airframe)
    except ValueError as e:
        raise Rejected(str(e)) from None
    for v in m.controls[4:]:
        if v != 0.0 and not math.isfinite(v):
            raise Rejected("controls[4..7] must be finite")
    return wrench(u[0], (u[1], u[2], u[3]))


OUTPUTS: dict = {s.name: s for s in (
    OutputSpec("attitude", "attitude", "SET_ATTITUDE_TARGET", True, _attitude_target_refusal, _attitude_message,
               _fill_attitude, _decode_attitude),
    OutputSpec("rates", "rates", "SET_ATTITUDE_TARGET", True, _attitude_target_refusal, _rates_message,
               _fill_rates, _decode_rates),
    OutputSpec("actuator", "wrench", "SET_ACTUATOR_CONTROL_TARGET", False, _actuator_refusal, _actuator_message,
               _fill_actuator, _decode_actuator),
)}
OUTPUT_NAMES = tuple(OUTPUTS)


def get(name: str) -> OutputSpec:
    try:
        return OUTPUTS[name]
    except KeyError:
        raise ValueError(f"output must be one of {', '.join(OUTPUTS)}, got {name!r}") from None


def thrust_setup_params(output: str, profile) -> tuple:
    """The (name, value) PARAM_SETs that make this output's thrust mean thrust on the autopilot `profile`
    (quadlink.autopilots): its thrust_setup_params for a hover-scaled output (ArduPilot: GUID_OPTIONS bit 3),
    () otherwise. The demo, the benches and the flight matrix set them before they fly."""
    return tuple(profile.thrust_setup_params) if get(output).hover_scaled else ()


def register(spec: OutputSpec) -> OutputSpec:
    """Add an output (tests, extensions); its decoder is found by message type (see decode_setpoint)."""
    OUTPUTS[spec.name] = spec
    return spec


def attitude_target_output(type_mask: int, rates_all_or_none: bool) -> OutputSpec:
    """Which output a SET_ATTITUDE_TARGET is, from its type_mask; raises Rejected."""
    if type_mask & MASK_THROTTLE_IGNORE:
        raise Rejected("throttle-ignore (type_mask bit 64) is not supported")
    if type_mask & MASK_THRUST_BODY:
        raise Rejected("THRUST_BODY_SET (type_mask bit 32) is not supported")
    rate_bits = type_mask & 7
    if rates_all_or_none and rate_bits not in (0, 7):
        raise Rejected(f"type_mask {type_mask}: give all three body rates or none")
    if not type_mask & TYPE_MASK_RATES:
        return OUTPUTS["attitude"]
    if rate_bits & 3 == 0:
        return OUTPUTS["rates"]
    raise Rejected(f"type_mask {type_mask}: neither attitude nor body rates given")


def decode_setpoint(m, airframe, profile, thrust_is_thrust: bool = True) -> tuple:
    """An offboard output message -> (OutputSpec, Command, thrust 0..1 as sent or None); raises Rejected.

    profile (quadlink.autopilots): rates_all_or_none, thrust_min_as_thrust. thrust_is_thrust False (ArduPilot
    without GUID_OPTIONS bit 3): thrust is a climb-rate command, so the Command's thrust_N is NaN and the caller
    turns the returned thrust (0..1) into a climb rate."""
    t = m.get_type()
    if t == "SET_ATTITUDE_TARGET":
        thrust = m.thrust
        if not _finite(thrust):
            raise Rejected("thrust not finite")
        lo = profile.thrust_min_as_thrust if thrust_is_thrust else 0.0
        if not lo <= thrust <= 1.0:
            raise Rejected(f"thrust {thrust:g} outside [{lo:g}, 1]")
        spec = attitude_target_output(m.type_mask, profile.rates_all_or_none)
        cmd = spec.decode(m, airframe, thrust if thrust_is_thrust else None)
        return spec, cmd, thrust
    for spec in OUTPUTS.values():
        if spec.message == t:
            return spec, spec.decode(m, airframe, None), None
    raise Rejected(f"{t} is not an output message")


class Encoder:
    """encoder.fill(t_ms, command) -> the message to send (one object, refilled every tick)."""

    def __init__(self, output: str, mav, target_system: int, target_component: int, airframe,
                 thrust_max_N: float):
        self.spec = get(output)
        self.airframe = airframe
        self.inv_thrust_max = 1.0 / thrust_max_N
        self.thrust = 0.0                      # last normalized thrust (for logs)
        self.msg = self.spec.new_message(mav, target_system, target_component)

    def fill(self, t_ms: int, cmd: Command):
        """Raises ValueError (message untouched) on a non-finite command."""
        self.thrust = self.spec.fill(self.msg, t_ms, cmd, self.inv_thrust_max, self.airframe)
        return self.msg
