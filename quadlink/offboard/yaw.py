"""The heading reference sent to an autopilot (attitude / rates outputs): a turn the autopilot and the rotors can
follow while the position loop flies (issue 14, the 90-degree yaw steps).

Why. The paper's cascade filters the yaw command with the same critically damped filter as roll and pitch
(25 rad/s): a 90-degree yaw step becomes a turn of ~0.2 s that asks for ~140 rad/s^2. The paper's own attitude
SMC cannot give that (its rotors are saturated by the climb) and turns the heading after the translation, which
is what the offline `simulate` settling is. A real autopilot does turn: PX4 (MC_YAW_P, MC_YAWRATE_MAX) and
ArduPilot (ATC_ACCEL_Y_MAX 270 deg/s^2, its square-root yaw controller) turn at their own limits, and the yaw
torque of that turn comes out of the collective thrust at high throttle (PX4's allocator keeps yaw inside a 15 %
margin above the top and then lowers the thrust; ArduPilot's AP_MotorsMatrix lowers the throttle to fit
roll + pitch + yaw under the top). During a climb quadlink asks for ~85 % thrust: the turn steals the climb, the
z loop saturates the thrust, and the tilt budget that is left for x/y (controller.update_position: the tilt
may only use the thrust above the vertical force) is zero -- the step settles 1.5-2.5x offline.

What. `YawShaper` replaces the yaw command filter of the controller (`ctl.filt_psi`, same step/reset interface:
step(command) -> (r, r', r'')): the reference turns the shortest way round (wrapped at +-180 deg) with
|r''| <= accel_max and |r'| <= rate_max, time-optimally (the square-root profile of ArduPilot's
sqrt_controller: speed = sqrt(2 a (|e| - d/2)) far from the target, k e within d = a / k^2), so its rate and
acceleration are exact feed-forward; a command that itself moves (a path's heading) is fed forward at its own rate
(a jump, i.e. a step, is not). `limits()` picks the limits:

    rate_max   the autopilot's own yaw-rate limit (PX4 MC_YAWRATE_MAX, ArduPilot ATC_RATE_Y_MAX when > 0),
               capped at RATE_MAX_RAD_S
    accel_max  YAW_TORQUE_SHARE of the airframe's yaw authority (4 d w_max^2 / Izz: the yaw torque of all
               four rotors' full differential range), capped by ArduPilot's ATC_ACCEL_Y_MAX when reported:
               the turn's torque then fits in the thrust headroom the climb leaves, so it costs no lift

The vehicle's heading follows the shaped reference, so the heading in which the position loop tilts (the
measured one) and the heading the autopilot builds its thrust direction from (the one sent) stay close.
"""
from __future__ import annotations

import math

from quadlink.core.ops import wrap_angle

YAW_TORQUE_SHARE = 0.08         # of the rotors' full differential yaw range a turn may use
RATE_MAX_RAD_S = math.radians(120.0)
ACCEL_MIN_RAD_S2 = math.radians(30.0)
K_LINEAR_1_S = 10.0             # the approach's time constant near the target: 1 / K_LINEAR_1_S
PARAM_NAMES = {"px4": ("MC_YAWRATE_MAX",), "ardupilot": ("ATC_RATE_Y_MAX", "ATC_ACCEL_Y_MAX")}


def param_names(model: str) -> tuple:
    """The yaw-limit parameters of an autopilot's inner-response model (profile.inner_response_model)."""
    return PARAM_NAMES.get(model, ())


def limits(airframe, values: dict | None = None) -> tuple[float, float, dict]:
    """(rate_max [rad/s], accel_max [rad/s^2], sources) from the airframe and the parameters the autopilot
    reported (`values`: name -> value or None)."""
    values = values or {}
    src = {}
    authority = 4.0 * airframe.drag_coeff_N_m_s2 * airframe.omega_max_rad_s ** 2 / airframe.izz_kg_m2
    accel = max(ACCEL_MIN_RAD_S2, YAW_TORQUE_SHARE * authority)
    src["accel"] = f"{YAW_TORQUE_SHARE:g} x yaw authority {authority:.1f} rad/s^2"
    rate = RATE_MAX_RAD_S
    src["rate"] = "default"
    for name in ("MC_YAWRATE_MAX", "ATC_RATE_Y_MAX"):          # deg/s; ArduPilot 0 = no limit
        v = values.get(name)
        if v is not None and math.isfinite(float(v)) and float(v) > 0.0 and math.radians(float(v)) < rate:
            rate, src["rate"] = math.radians(float(v)), name
    v = values.get("ATC_ACCEL_Y_MAX")                          # cdeg/s^2; 0 = no shaping
    if v is not None and math.isfinite(float(v)) and float(v) > 0.0 and math.radians(float(v) / 100.0) < accel:
        accel, src["accel"] = math.radians(float(v) / 100.0), "ATC_ACCEL_Y_MAX"
    return rate, accel, src


def sqrt_speed(err: float, accel: float, k: float) -> float:
    """Speed toward a target `err` away that can still stop on it at deceleration `accel`: k err within
    accel / k^2 of it, sqrt(2 accel (|err| - accel / (2 k^2))) beyond (continuous, ArduPilot's sqrt_controller)."""
    d = accel / (k * k)
    a = abs(err)
    if a <= d:
        return k * err
    return math.copysign(math.sqrt(2.0 * accel * (a - 0.5 * d)), err)


class YawShaper:
    """Drop-in for the controller's yaw CommandFilter: step(command) -> (r, r', r'') of a heading reference
    turning the shortest way to `command` with |r'| <= rate_max, |r''| <= accel_max. r is not wrapped (like
    the filter's; the controller wraps the error)."""

    def __init__(self, rate_max_rad_s: float, accel_max_rad_s2: float, dt: float, k_1_s: float = K_LINEAR_1_S,
                 lead_s: float = 0.0):
        for name, v in (("rate_max_rad_s", rate_max_rad_s), ("accel_max_rad_s2", accel_max_rad_s2), ("dt", dt),
                        ("k_1_s", k_1_s)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"YawShaper {name} must be finite and > 0, got {v!r}")
        if not (isinstance(lead_s, (int, float)) and math.isfinite(lead_s) and 0.0 <= lead_s <= 1.0):
            raise ValueError(f"YawShaper lead_s must be in [0, 1] s, got {lead_s!r}")
        self.rate_max, self.accel_max, self.dt, self.k = rate_max_rad_s, accel_max_rad_s2, dt, k_1_s
        # attitude output: the heading is sent this far ahead along the shaped turn (r + lead r', r' + lead r''), so
        # an autopilot whose heading follows its setpoint as a first-order lag of lead_s (PX4 1 / MC_YAW_P) flies
        # the shaped turn itself; 0 for the rates output (its yaw rate is fed forward instead)
        self.lead_s = lead_s
        self.r = self.v = 0.0
        self._cmd = None
        # a step that starts on the ground holds the heading it has until lift-off (hold_heading)
        self.held = False

    def reset(self, r, v=0.0):
        self.r, self.v = float(r), max(-self.rate_max, min(self.rate_max, float(v)))
        self._cmd = None

    def step(self, command):
        if self.held:                              # on the ground: the heading the vehicle has, not turning
            self.v, self._cmd = 0.0, None
            return self.r, 0.0, 0.0
        r, v, dt, am = self.r, self.v, self.dt, self.accel_max
        e = wrap_angle(command - r)
        # a command that moves (a path's heading) is fed forward at its own rate; a jump (a step) is not
        prev, self._cmd = self._cmd, command
        ff = 0.0 if prev is None else wrap_angle(command - prev) / dt
        if abs(ff) > self.rate_max:
            ff = 0.0
        # the speed that still stops on the target, one step ahead (the semi-implicit update below moves r by the
        # new speed), within the rate limit
        want = ff + sqrt_speed(e - (v - ff) * dt, am, self.k)
        want = max(-self.rate_max, min(self.rate_max, want))
        a = (want - v) / dt
        a = am if a > am else -am if a < -am else a
        self.v = v + a * dt
        self.r = r + self.v * dt
        lead = self.lead_s
        if lead:
            return r + lead * v, v + lead * a, a
        return r, v, a


def restart_heading(ctl, state) -> None:
    """After the controller restarted at the model 12-list `state` (a step or leg start, the resume after a stall:
    offboard/loop.restart), a shaped heading (YawShaper as ctl.filt_psi) restarts at the measured heading *and
    yaw rate* (state[4], state[5]; capped at rate_max), not at rest: the controller's start() resets the filter
    with the heading only, so a vehicle turning at r when quadlink froze was sent a heading that stopped at once
    (a rate step of -r the autopilot flies at its own yaw limits) and then started the turn again."""
    fp = getattr(ctl, "filt_psi", None)
    if isinstance(fp, YawShaper):
        fp.reset(state[4], state[5])


def hold_heading(ctl, on_ground: bool, psi_rad: float) -> None:
    """A step that starts on the ground turns its heading only once it has lifted off, as the autopilots' own
    take-offs do (ArduPilot keeps the yaw target at the current heading while landed, PX4's take-off holds it).
    The vehicle cannot turn on its skids, so the autopilot's yaw error grows with the shaped turn and its yaw torque
    saturates; both mixers then lower the collective to fit the yaw (ArduPilot's AP_MotorsMatrix throttle
    adjustment, PX4's yaw margin): measured, a vehicle with MOT_THST_HOVER 0.62 and 20 ms motors never left the
    ground on a 60-degree (-4, 5, -1) step (120 s timeout, attitude and rates outputs). While on_ground the shaped
    heading stays at the measured one (psi_rad: the skids may let it creep) and does not turn."""
    fp = getattr(ctl, "filt_psi", None)
    if isinstance(fp, YawShaper):
        if on_ground:
            fp.r = fp.r + wrap_angle(psi_rad - fp.r)
        fp.held = on_ground


def follow_heading(ctl, psi_rad: float) -> None:
    """Keep the controller's roll/pitch command filters (ctl.filt_phi, ctl.filt_theta) in the frame of the measured
    heading. The position loop expresses its tilt in the heading it measures each tick; while the heading turns,
    the filters' state (a tilt and its rate, in the heading frame of earlier ticks) is stale: a world-fixed
    thrust direction then shows up as a ramp the filter lags (wrong direction) and as a filter rate (which the
    rates output would add to its own heading-turn term). When the heading has turned by d since the last call,
    the state is turned by -d: the heading-frame tilt vector (theta, -phi) rotated, small-angle like the filters."""
    prev = getattr(ctl, "_filter_heading_rad", None)
    ctl._filter_heading_rad = psi_rad
    if prev is None:
        return
    d = wrap_angle(psi_rad - prev)
    if d == 0.0:
        return
    c, s = math.cos(d), math.sin(d)
    fp, ft = ctl.filt_phi, ctl.filt_theta
    fp.r, ft.r = s * ft.r + c * fp.r, c * ft.r - s * fp.r
    fp.v, ft.v = s * ft.v + c * fp.v, c * ft.v - s * fp.v
