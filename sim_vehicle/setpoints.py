"""Offboard/guided setpoints: validate the MAVLink message, convert NED/FRD -> paper frame (quadlink.core.frames).

Each parser returns a Setpoint or raises Rejected(reason). The outputs quadlink fly sends (attitude, rates,
actuator) are decoded by quadlink.outputs (next to their encoders); the autopilot's rules come from its profile
(quadlink.autopilots: position_frames, rates_all_or_none, thrust_min_as_thrust, attitude_thrust_is_thrust).
Rules (PX4 mavlink_receiver, ArduPilot GCS_MAVLink):
- SET_POSITION_TARGET_LOCAL_NED: frames LOCAL_NED (1) and BODY_NED (8); ArduPilot also
  LOCAL_OFFSET_NED (7) and BODY_OFFSET_NED (9). type_mask ignore bits 1/2/4 position, 8/16/32 velocity,
  64/128/256 acceleration, 512 force, 1024 yaw, 2048 yaw rate. Supported: position, velocity, position+velocity
  (velocity then only a hint: the SMC tracks the position). Each group all-or-nothing. Acceleration/force: refused.
- SET_ATTITUDE_TARGET (§1.1 PX4-RX, §2 AP-GCS): attitude used if bit 128 clear, else body rates if bits 1,2
  clear (ArduPilot: all three rates or none). Quaternion must be finite and unit length +-1e-3. Throttle-ignore
  (64) and THRUST_BODY_SET (32, absent from pymavlink 2.4.50's dialect) are refused. Thrust in [0, 1]
  (ArduPilot thrust mode: [-1, 1], negative clipped to 0). ArduPilot without GUID_OPTIONS bit 3: thrust is a
  climb rate, 0.5 hold, 1 = +WPNAV_SPEED_UP, 0 = -WPNAV_SPEED_DN (AP-PARAMS).
- SET_ACTUATOR_CONTROL_TARGET group 0 (quadlink.core.actuator; not in PX4 >= 1.14, a sim_vehicle extension).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadlink import outputs
from quadlink.control.protocol import BodyWrench, ThrustAttitude
from quadlink.core.frames import flip_vec, yaw_ned_from_paper, yaw_paper_from_ned, yaw_rate_paper_from_ned

MAX_ABS_POS_M = 10_000.0
MAX_ABS_VEL_M_S = 100.0
MAX_ABS_RATE_RAD_S = outputs.MAX_ABS_RATE_RAD_S


Rejected = outputs.Rejected          # a setpoint that is not acted on; str() is the reason


@dataclass
class Setpoint:
    kind: str                      # position | velocity | attitude | rates | actuator
    source: tuple = (0, 0)         # (sysid, compid)
    pos: tuple | None = None       # paper frame [m]
    vel: tuple | None = None       # paper frame [m/s]
    yaw: float | None = None       # paper psi [rad]
    yaw_rate: float | None = None  # paper psi_dot [rad/s]
    att: tuple | None = None       # paper (phi, theta, psi) [rad]
    rates: tuple | None = None     # paper (p, q, r) [rad/s]
    thrust_N: float | None = None
    climb_rate: float | None = None   # ArduPilot climb-rate thrust mode, paper z up [m/s]
    u: tuple | None = None         # actuator: (U1..U4)
    t_us: int = 0                  # simulated time received


def _finite(*vals):
    return all(math.isfinite(v) for v in vals)


def position_target(m, state, profile) -> Setpoint:
    frames_ok = profile.position_frames
    if m.coordinate_frame not in frames_ok:
        raise Rejected(f"coordinate_frame {m.coordinate_frame} not supported (use {', '.join(map(str, frames_ok))})")
    tm = m.type_mask
    pos_ign, vel_ign, acc_ign = tm & 7, tm & 56, tm & 448
    if tm & 512 or acc_ign != 448:
        raise Rejected("acceleration/force setpoints are not supported")
    if pos_ign not in (0, 7) or vel_ign not in (0, 56):
        raise Rejected(f"type_mask {tm}: position and velocity must each be given all or none")
    if pos_ign == 7 and vel_ign == 56:
        raise Rejected(f"type_mask {tm}: neither position nor velocity given")
    sp = Setpoint("position" if pos_ign == 0 else "velocity")
    body = m.coordinate_frame in (8, 9)
    offset = m.coordinate_frame in (7, 9)
    # heading for body frames: the vehicle's yaw, NED (= -psi)
    yaw_ned = yaw_ned_from_paper(state[4])
    cy, sy = math.cos(yaw_ned), math.sin(yaw_ned)
    if pos_ign == 0:
        n, e, d = m.x, m.y, m.z
        if not _finite(n, e, d) or max(abs(n), abs(e), abs(d)) > MAX_ABS_POS_M:
            raise Rejected("position not finite or beyond 10 km")
        if body:
            n, e = cy * n - sy * e, sy * n + cy * e
        px, py, pz = flip_vec((n, e, d))
        if body or offset:
            px, py, pz = px + state[8], py + state[10], pz + state[6]
        sp.pos = (px, py, pz)
    if vel_ign == 0:
        vn, ve, vd = m.vx, m.vy, m.vz
        if not _finite(vn, ve, vd) or max(abs(vn), abs(ve), abs(vd)) > MAX_ABS_VEL_M_S:
            raise Rejected("velocity not finite or beyond 100 m/s")
        if body:
            vn, ve = cy * vn - sy * ve, sy * vn + cy * ve
        sp.vel = flip_vec((vn, ve, vd))
    if not tm & 1024:
        if not _finite(m.yaw):
            raise Rejected("yaw not finite")
        sp.yaw = yaw_paper_from_ned(m.yaw)
    if not tm & 2048:
        if not _finite(m.yaw_rate) or abs(m.yaw_rate) > MAX_ABS_RATE_RAD_S:
            raise Rejected("yaw_rate not finite or too large")
        sp.yaw_rate = yaw_rate_paper_from_ned(m.yaw_rate)
    return sp


def output_target(m, airframe, profile, thrust_is_thrust: bool, speed_up: float, speed_dn: float) -> Setpoint:
    """SET_ATTITUDE_TARGET / SET_ACTUATOR_CONTROL_TARGET -> Setpoint, by the output registry's decoders
    (quadlink.outputs: type-mask rules, quaternion/rate/actuator checks, thrust scaling). With thrust as a
    climb-rate command (profile.attitude_thrust_is_thrust False), 0.5 holds, 1 = +speed_up, 0 = -speed_dn."""
    try:
        spec, cmd, thrust = outputs.decode_setpoint(m, airframe, profile, thrust_is_thrust)
    except outputs.Rejected as e:
        raise Rejected(str(e)) from None
    if isinstance(cmd, BodyWrench):
        return Setpoint(spec.name, u=(cmd.thrust_N, *cmd.torque_N_m))
    if isinstance(cmd, ThrustAttitude):
        sp = Setpoint(spec.name, att=cmd.attitude_rad)
    else:
        sp = Setpoint(spec.name, rates=cmd.rates_rad_s)
    if thrust_is_thrust:
        sp.thrust_N = cmd.thrust_N
    else:
        sp.climb_rate = (thrust - 0.5) * 2.0 * (speed_up if thrust >= 0.5 else speed_dn)
    return sp
