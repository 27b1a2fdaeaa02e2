"""Offboard setpoint encoding for the flight: quadlink.outputs' encoders (one per output: message, type mask,
thrust scaling, frames), plus the flight's rule that a non-finite command is never sent.

Which attitude: the *filtered* reference `SMCController.attitude_ref` (the paper cascade's own command
filter, 25 rad/s critically damped), not the raw position-loop output. The raw output carries the position
SMC's sign-function chatter (k_switch_xy, up to the 125 Hz Nyquist rate of a 250 Hz loop); the filter
attenuates it ~1000x before it reaches a real autopilot's attitude loop, at the cost of ~0.08 s of lag
(the bundled vehicle's onboard SMC filters once more; flown x/y rise times stay within ~7 % of `simulate`).
The rates output sends eq (25)'s body rates, which are built on the same filtered reference.

Thrust (attitude / rates): `thrust = clip(U1 / T_max, 0, 1)` with T_max = m g / hover_throttle, the hover
throttle read from the vehicle (the profile's hover_thrust_param: PX4 MPC_THR_HOVER, ArduPilot MOT_THST_HOVER).
This assumes the autopilot's thrust setpoint is linear in force (PX4 THR_MDL_FAC = 1, or the vehicle's own
thrust curve linearizes it) -- see docs/flying-real-vehicles.md.

The message objects are created once and refilled every tick (no per-tick allocation beyond Python floats).
"""
from __future__ import annotations

from quadlink import outputs
from quadlink.control.protocol import Command, ThrustAttitude, ThrustRates, wrench
from quadlink.offboard.safety import FlightAbort

OUTPUTS = outputs.OUTPUT_NAMES
TYPE_MASK_ATTITUDE, TYPE_MASK_RATES = outputs.TYPE_MASK_ATTITUDE, outputs.TYPE_MASK_RATES


class SetpointEncoder(outputs.Encoder):
    """encoder.fill(t_ms, command) -> the message to send (the same object every time). A NaN/Inf never goes
    on the wire (the vehicle would reject it and fly the last setpoint until its failsafe): FlightAbort instead,
    which lands the vehicle, and the message keeps the last valid setpoint."""

    def fill(self, t_ms: int, cmd: Command):
        try:
            return super().fill(t_ms, cmd)
        except ValueError as e:
            raise FlightAbort(f"controller produced a {e}: not sent") from None

    # the cascade's stages as separate numbers (the flight loop's tick)
    def attitude(self, t_ms: int, phi: float, theta: float, psi: float, u1_N: float):
        return self.fill(t_ms, ThrustAttitude(u1_N, (phi, theta, psi)))

    def rates(self, t_ms: int, p: float, q: float, r: float, u1_N: float):
        return self.fill(t_ms, ThrustRates(u1_N, (p, q, r)))

    def actuator(self, t_us: int, u):
        return self.fill(t_us // 1000, wrench(u[0], (u[1], u[2], u[3])))   # the BodyWrench, built 2x cheaper
