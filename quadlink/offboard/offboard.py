"""Offboard setpoint encoding for the three outputs; paper-frame commands in, NED/FRD MAVLink out.

    attitude  SET_ATTITUDE_TARGET (82): attitude quaternion + normalized collective thrust.
              type_mask = 7 (ignore all three body rates: ArduPilot rejects a partial set, reference §2;
              PX4 then uses the quaternion, reference §1.1).
    rates     SET_ATTITUDE_TARGET (82): body rates (FRD) + thrust, type_mask = 128 (ignore attitude);
              q = identity (a unit quaternion, so ArduPilot's unit check passes either way).
    actuator  SET_ACTUATOR_CONTROL_TARGET (139), group 0: quadlink.core.actuator.normalize(U1..U4) (the scaling
              sim_vehicle uses to undo it), controls[4..7] = 0. Refused on PX4 >= 1.14 (detect.py).

Frames: quadlink.core.frames does every sign flip: Euler (phi, theta, psi) -> NED (phi, -theta, -psi) -> quaternion
rotating LOCAL_NED into BODY_FRD (ML-XML SET_ATTITUDE_TARGET.q); body rates (p, q, r) -> (p, -q, -r).

Which attitude: the *filtered* reference `SMCController.attitude_ref` (the paper cascade's own command
filter, 25 rad/s critically damped), not the raw position-loop output. The raw output carries the position
SMC's sign-function chatter (k_switch_xy, up to the 125 Hz Nyquist rate of a 250 Hz loop); the filter
attenuates it ~1000x before it reaches a real autopilot's attitude loop, at the cost of ~0.08 s of lag
(the bundled vehicle's onboard SMC filters once more; flown x/y rise times stay within ~7 % of `simulate`).
The rates output sends eq (25)'s body rates, which are built on the same filtered reference.

Thrust (reference §1.1, §2, frames.md "U1 -> normalized thrust"): `thrust = clip(U1 / T_max, 0, 1)` with
T_max = m g / hover_throttle, hover_throttle read from the vehicle (PX4 MPC_THR_HOVER, ArduPilot
MOT_THST_HOVER). This assumes the autopilot's thrust setpoint is linear in force (PX4 THR_MDL_FAC = 1, or the
vehicle's own thrust curve linearizes it) -- see docs/flying-real-vehicles.md.

The message objects are created once and refilled every tick (no per-tick allocation beyond Python floats).
"""
from __future__ import annotations

import math

from quadlink.core import actuator
from quadlink.core.frames import euler_to_quat, flip_euler, flip_vec
from quadlink.link import mavlink
from quadlink.offboard.safety import FlightAbort

OUTPUTS = ("attitude", "rates", "actuator")
TYPE_MASK_ATTITUDE = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                      | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                      | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)          # 7
TYPE_MASK_RATES = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE                      # 128


def _clip01(v):
    return 0.0 if v < 0.0 else 1.0 if v > 1.0 else v


def _check_finite(what: str, *values) -> None:
    """Never put NaN/Inf on the wire (the vehicle would reject it and fly the last setpoint until its failsafe):
    end the flight instead, which lands the vehicle."""
    if not all(math.isfinite(v) for v in values):
        raise FlightAbort(f"controller produced a non-finite {what} setpoint {values!r}: not sent")


class SetpointEncoder:
    """encoder.fill(t_ms, controller_outputs...) -> the message to send (the same object every time)."""

    def __init__(self, output: str, mav, target_system: int, target_component: int, airframe,
                 thrust_max_N: float):
        if output not in OUTPUTS:
            raise ValueError(f"output must be one of {', '.join(OUTPUTS)}, got {output!r}")
        self.output, self.airframe = output, airframe
        self.inv_thrust_max = 1.0 / thrust_max_N
        self.thrust = 0.0                      # last normalized thrust (for logs)
        if output == "actuator":
            self.msg = mav.set_actuator_control_target_encode(0, 0, target_system, target_component, [0.0] * 8)
        else:
            mask = TYPE_MASK_ATTITUDE if output == "attitude" else TYPE_MASK_RATES
            self.msg = mav.set_attitude_target_encode(0, target_system, target_component, mask,
                                                      [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0)

    def attitude(self, t_ms: int, phi: float, theta: float, psi: float, u1_N: float):
        _check_finite("attitude", phi, theta, psi, u1_N)
        m = self.msg
        m.time_boot_ms = t_ms & 0xFFFFFFFF
        m.q = list(euler_to_quat(*flip_euler(phi, theta, psi)))
        m.thrust = self.thrust = _clip01(u1_N * self.inv_thrust_max)
        return m

    def rates(self, t_ms: int, p: float, q: float, r: float, u1_N: float):
        _check_finite("rates", p, q, r, u1_N)
        m = self.msg
        m.time_boot_ms = t_ms & 0xFFFFFFFF
        m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate = flip_vec((p, q, r))
        m.thrust = self.thrust = _clip01(u1_N * self.inv_thrust_max)
        return m

    def actuator(self, t_us: int, u):
        _check_finite("actuator", *u)
        m = self.msg
        m.time_usec = t_us
        c = actuator.normalize(u, self.airframe)
        m.controls[0], m.controls[1], m.controls[2], m.controls[3] = c
        self.thrust = c[3]
        return m
