"""Normalized actuator controls <-> the paper's (U1, U2, U3, U4): the one scaling both sides use.

MAVLink SET_ACTUATOR_CONTROL_TARGET group 0 carries PX4's old `actuator_controls_0` layout
(PX4 `msg/actuator_controls.msg`, release/1.13: INDEX_ROLL = 0, INDEX_PITCH = 1, INDEX_YAW = 2,
INDEX_THROTTLE = 3; https://github.com/PX4/PX4-Autopilot/blob/release/1.13/msg/actuator_controls.msg):

    controls[0]  roll torque   about body x (FRD), -1..1  x Airframe.torque_max_roll_N_m  (b l w_max^2)
    controls[1]  pitch torque  about body y (FRD), -1..1  x Airframe.torque_max_roll_N_m  (same arm, '+' layout)
    controls[2]  yaw torque    about body z (FRD), -1..1  x Airframe.torque_max_yaw_N_m   (2 d w_max^2)
    controls[3]  thrust, 0..1 x Airframe.thrust_max_N (4 b w_max^2), linear in force (hover = hover_throttle)
    controls[4..7] unused (0)

Torques cross the frame boundary through quadlink.core.frames.flip_vec: FRD (tau_x, tau_y, tau_z) = (U2, -U3, -U4).
Note PX4 >= 1.14 dropped this message (reference §1.1, PX4-#20837); only our own sim_vehicle acts on it.
"""
from __future__ import annotations

import math

from quadlink.core.frames import flip_vec
from quadlink.core.params import Airframe


def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


def normalize(u, airframe: Airframe):
    """(U1 [N], U2, U3, U4 [N m], paper frame) -> (roll, pitch, yaw, throttle) normalized, FRD, clipped."""
    u1, u2, u3, u4 = u
    tr, ty = airframe.torque_max_roll_N_m, airframe.torque_max_yaw_N_m
    roll, pitch, yaw = flip_vec((u2, u3, u4))
    return (_clip(roll / tr, -1.0, 1.0), _clip(pitch / tr, -1.0, 1.0), _clip(yaw / ty, -1.0, 1.0),
            _clip(u1 / airframe.thrust_max_N, 0.0, 1.0))


def denormalize(controls, airframe: Airframe):
    """(roll, pitch, yaw, throttle[, ...]) normalized FRD -> (U1, U2, U3, U4) paper frame.

    Raises ValueError if a value is not finite or out of range (torques -1..1, throttle 0..1)."""
    if len(controls) < 4:
        raise ValueError(f"need 4 controls (roll, pitch, yaw, throttle), got {len(controls)}")
    roll, pitch, yaw, thr = float(controls[0]), float(controls[1]), float(controls[2]), float(controls[3])
    if not (-1.0 <= roll <= 1.0 and -1.0 <= pitch <= 1.0 and -1.0 <= yaw <= 1.0 and 0.0 <= thr <= 1.0):
        for name, v, lo in (("roll", roll, -1.0), ("pitch", pitch, -1.0), ("yaw", yaw, -1.0), ("throttle", thr, 0.0)):
            if not math.isfinite(v) or not lo <= v <= 1.0:
                raise ValueError(f"actuator control {name} must be a finite number in [{lo:g}, 1], got {v!r}")
    tr, ty = airframe.torque_max_roll_N_m, airframe.torque_max_yaw_N_m
    u2, u3, u4 = flip_vec((roll * tr, pitch * tr, yaw * ty))
    return (thr * airframe.thrust_max_N, u2, u3, u4)


def thrust_to_normalized(u1_N: float, airframe: Airframe) -> float:
    """Collective thrust [N] -> SET_ATTITUDE_TARGET.thrust (0..1, linear in force)."""
    return _clip(u1_N / airframe.thrust_max_N, 0.0, 1.0)


def normalized_to_thrust(thrust: float, airframe: Airframe) -> float:
    """SET_ATTITUDE_TARGET.thrust (0..1) -> collective thrust [N]."""
    return thrust * airframe.thrust_max_N
