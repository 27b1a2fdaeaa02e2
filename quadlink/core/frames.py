"""The one frame boundary: paper frame (world NWU z-up, body FLU) <-> MAVLink (world NED, body FRD).

Mapping A of docs/frames.md (docs/model.md, "Frames"): T = diag(1, -1, -1), a 180 deg
rotation about x, takes NWU to NED and FLU to FRD, so
    position / velocity / acceleration   (N, E, D) = (x, -y, -z)
    Euler ZYX                            (roll, pitch, yaw)_NED = (phi, -theta, -psi)
    quaternion (w, x, y, z)              (w, x, -y, -z)
    body rates                           (p, -q, -r)
    torques                              (U2, -U3, -U4)
    body thrust                          (0, 0, +U1) FLU = (0, 0, -U1) FRD
The map is an involution (its own inverse), so each helper below converts both ways.

sim_vehicle converts its paper-frame state here on the way out (telemetry) and setpoints on the way in;
quadlink converts telemetry on the way in and setpoints on the way out. Nothing else flips a sign.
"""
from __future__ import annotations

import math

from quadlink.core.model import N_STATE, P, PHI, PSI, Q, R, THETA, VX, VY, VZ, X, Y, Z


def flip_vec(v):
    """(a, b, c) -> (a, -b, -c): position, velocity, acceleration, body rates, torques, both ways."""
    return (v[0], -v[1], -v[2])


def flip_euler(roll, pitch, yaw):
    """(phi, theta, psi) paper <-> (roll, pitch, yaw) NED; yaw wrapped to (-pi, pi]."""
    return roll, -pitch, wrap_pi(-yaw)


def flip_quat(q):
    """(w, x, y, z) paper <-> NED/FRD."""
    return (q[0], q[1], -q[2], -q[3])


def wrap_pi(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def euler_to_quat(roll, pitch, yaw):
    """ZYX Euler [rad] -> Hamilton quaternion (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll) (body->world)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def quat_to_euler(q):
    """Hamilton quaternion (w, x, y, z) -> ZYX Euler (roll, pitch, yaw) [rad]."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(-1.0 if s < -1.0 else 1.0 if s > 1.0 else s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def ned_from_paper_state(x):
    """Paper state (12) -> dict of NED/FRD quantities as MAVLink carries them (SI units, radians)."""
    roll, pitch, yaw = flip_euler(x[PHI], x[THETA], x[PSI])
    rates = flip_vec((x[P], x[Q], x[R]))
    return {
        "pos_ned_m": flip_vec((x[X], x[Y], x[Z])),
        "vel_ned_m_s": flip_vec((x[VX], x[VY], x[VZ])),
        "euler_ned_rad": (roll, pitch, yaw),
        "rates_frd_rad_s": rates,
    }


def paper_state_from_ned(pos_ned_m, vel_ned_m_s, euler_ned_rad, rates_frd_rad_s, out=None):
    """NED/FRD telemetry -> paper state (12); writes into `out` (a list of 12) when given."""
    s = out if out is not None else [0.0] * N_STATE
    s[X], s[Y], s[Z] = flip_vec(pos_ned_m)
    s[VX], s[VY], s[VZ] = flip_vec(vel_ned_m_s)
    s[PHI], s[THETA], s[PSI] = flip_euler(*euler_ned_rad)
    s[P], s[Q], s[R] = flip_vec(rates_frd_rad_s)
    return s


# ---------------------------------------------------------------------------------------------- RotorPy
# RotorPy (sim-vehicle --physics rotorpy) integrates in world ENU with body FLU (its px4_multirotor.py sends
# state['x'] as (east, north, up); ardupilot_multirotor.py names its quaternion "GLU -> ENU"), quaternions
# scalar-last (x, y, z, w), body -> world. ENU -> NWU is a -90 deg rotation about z:
#     position / velocity / wind           (N, W, U) = (y_enu, -x_enu, z_enu)
#     quaternion                            q_paper = q_z(-90 deg) * q_enu   (yaw_paper = yaw_enu - 90 deg)
#     body rates, forces, torques           unchanged (FLU on both sides)
_HALF = math.sqrt(0.5)


def paper_from_enu(v):
    """(east, north, up) -> paper (x North, y West, z up)."""
    return (v[1], -v[0], v[2])


def enu_from_paper(v):
    """paper (x North, y West, z up) -> (east, north, up)."""
    return (-v[1], v[0], v[2])


def paper_quat_from_enu_xyzw(q):
    """RotorPy quaternion (x, y, z, w) body FLU -> ENU  ->  paper (w, x, y, z) body FLU -> NWU."""
    x, y, z, w = q                      # q_z(-90) = (c, 0, 0, -c), c = sqrt(1/2), times (w, x, y, z)
    c = _HALF
    return (c * (w + z), c * (x + y), c * (y - x), c * (z - w))


def enu_xyzw_from_paper_quat(q):
    """paper (w, x, y, z) body FLU -> NWU  ->  RotorPy (x, y, z, w) body FLU -> ENU (q_z(+90) * q_paper)."""
    w, x, y, z = q
    c = _HALF
    return (c * (x - y), c * (y + x), c * (z + w), c * (w - z))


def paper_state_from_rotorpy(pos_enu_m, vel_enu_m_s, q_xyzw, rates_flu_rad_s, out=None):
    """RotorPy state (x, v, q, w) -> paper state (12, quadlink.core.model order); into `out` when given."""
    s = out if out is not None else [0.0] * N_STATE
    s[X], s[Y], s[Z] = (float(v) for v in paper_from_enu(pos_enu_m))          # plain floats, not numpy scalars
    s[VX], s[VY], s[VZ] = (float(v) for v in paper_from_enu(vel_enu_m_s))
    s[PHI], s[THETA], s[PSI] = quat_to_euler(tuple(float(v) for v in paper_quat_from_enu_xyzw(q_xyzw)))
    s[P], s[Q], s[R] = float(rates_flu_rad_s[0]), float(rates_flu_rad_s[1]), float(rates_flu_rad_s[2])
    return s


def rotorpy_from_paper_state(x):
    """Paper state (12) -> RotorPy (pos ENU, vel ENU, quaternion (x, y, z, w), body rates FLU), as tuples."""
    q = enu_xyzw_from_paper_quat(euler_to_quat(x[PHI], x[THETA], x[PSI]))
    return (enu_from_paper((x[X], x[Y], x[Z])), enu_from_paper((x[VX], x[VY], x[VZ])), q, (x[P], x[Q], x[R]))


# ---------------------------------------------------------------------------------------------- the types
# VehicleState / StateBatch (quadlink.core.state) and the Commands (quadlink.control.protocol) carry their frame;
# to_mavlink / to_paper convert them (mapping A above) and refuse a value that is already in the target frame.
def ned_from_paper(v):
    """Paper (x, y, z up) -> NED (N, E, D): positions, velocities, accelerations, targets (a tuple)."""
    return flip_vec(v)


def paper_from_ned(v):
    """NED (N, E, D) -> paper (x, y, z up)."""
    return flip_vec(v)


def yaw_ned_from_paper(psi: float) -> float:
    """Paper yaw (CCW from North, z up) -> NED yaw (CW from North), wrapped to (-pi, pi]."""
    return wrap_pi(-psi)


def yaw_paper_from_ned(yaw: float) -> float:
    """NED yaw -> paper yaw, wrapped to (-pi, pi]."""
    return wrap_pi(-yaw)


def yaw_rate_paper_from_ned(r: float) -> float:
    """A yaw rate about NED/FRD down -> about the paper's up axis (and back: the map is an involution)."""
    return -r


def up_from_down(d):
    """A NED down component (D, or a down speed) -> the same quantity positive up (altitude, climb rate)."""
    return -d


def _flip_state(s, frame):
    from quadlink.core.state import StateBatch, VehicleState
    if isinstance(s, StateBatch):
        import numpy as np                     # only for batches (numpy costs a process ~50 ms to import)
        sign = np.array([1.0, -1.0, -1.0])
        att = s.attitude_rad * sign
        a = np.fmod(att[:, 2] + math.pi, 2.0 * math.pi)
        att[:, 2] = np.where(a <= 0.0, a + 2.0 * math.pi, a) - math.pi      # as wrap_pi: (-pi, pi]
        return StateBatch(s.position_m * sign, s.velocity_m_s * sign, att, s.rates_rad_s * sign, s.t_s, frame,
                          s.omega_rel_rad_s)
    if isinstance(s, VehicleState):
        return VehicleState(flip_vec(s.position_m), flip_vec(s.velocity_m_s), flip_euler(*s.attitude_rad),
                            flip_vec(s.rates_rad_s), s.t_s, frame, s.omega_rel_rad_s)
    return None


def _flip_command(c, frame):
    from quadlink.control.protocol import BodyWrench, ThrustAttitude, ThrustRates
    if isinstance(c, BodyWrench):
        return BodyWrench(c.thrust_N, flip_vec(c.torque_N_m), frame)
    if isinstance(c, ThrustAttitude):
        return ThrustAttitude(c.thrust_N, flip_euler(*c.attitude_rad), flip_vec(c.rates_ff_rad_s), frame)
    if isinstance(c, ThrustRates):
        return ThrustRates(c.thrust_N, flip_vec(c.rates_rad_s), frame)
    return None


def _convert(obj, frm, to):
    if getattr(obj, "frame", None) != frm:
        raise ValueError(f"to_{to}() needs a {frm}-frame value, got {type(obj).__name__} in frame "
                         f"{getattr(obj, 'frame', None)!r}")
    out = _flip_state(obj, to) or _flip_command(obj, to)
    if out is None:
        raise TypeError(f"cannot convert a {type(obj).__name__} between frames")
    return out


def to_mavlink(obj):
    """A paper-frame VehicleState, StateBatch, BodyWrench, ThrustAttitude or ThrustRates -> the same in the
    MAVLink frame (NED / FRD; Euler as MAVLink's ATTITUDE, yaw wrapped to (-pi, pi])."""
    return _convert(obj, "paper", "mavlink")


def to_paper(obj):
    """The inverse of to_mavlink (the map is an involution; only the frame label differs)."""
    return _convert(obj, "mavlink", "paper")
