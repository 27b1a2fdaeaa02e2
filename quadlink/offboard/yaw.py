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
    accel_max  YAW_TORQUE_SHARE of the vehicle's yaw authority (4 d w_max^2 / Izz: the yaw torque of all
               four rotors' full differential range; the airframe's, scaled by the vehicle's thrust-to-weight over
               the airframe's: authority_rad_s2), capped by ArduPilot's ATC_ACCEL_Y_MAX when reported:
               the turn's torque then fits in the thrust headroom the climb leaves, so it costs no lift

The vehicle's heading follows the shaped reference, so the heading in which the position loop tilts (the
measured one) and the heading the autopilot builds its thrust direction from (the one sent) stay close.

Rates output to an autopilot that integrates them (ArduPilot). ArduPilot's rate input is an attitude-holding loop:
AC_AttitudeControl::input_rate_bf_roll_pitch_yaw slews the body rates it is sent at ATC_ACCEL_x_MAX (with
ATC_RATE_FF_ENAB), rotates its attitude target by them every loop and flies to that target with its own angle
loop. quadlink's yaw term, the shaped rate plus k_yaw x (shaped - *measured* heading), then closes a second
integrating loop around it: whenever the vehicle's yaw lags (its torque comes out of the collective at the top,
AP_MotorsMatrix), the autopilot's target runs ahead *and* quadlink asks for more rate, and the heading swings
through the reference. Measured on a vehicle with little thrust headroom (0.85 kg on the OS4's rotors:
MOT_THST_HOVER 0.62, 20 ms motors, drag 0.1 N s/m; lockstep, --output rates) in a climb at full thrust, NED
(10, -10, -10)@90: the yaw rate swings +-0.5 rad/s around the shaped one (r 2.2 rad/s against 1.4 sent, then
0.25 against 0.9), the heading crosses the reference four times; even without a turn the P loop on the
disturbed heading (2 deg) keeps the yaw torque busy in the saturated mixer. So for such an autopilot (profile
inner_response_model in INTEGRATING_RATE_MODELS; compensate.configure installs it as YawShaper.target) the yaw
term steers `HeadingTarget`, quadlink's copy of the autopilot's heading target: the body rates it sent, turned
into the heading rate of a tilted target ((q sin phi + r cos phi) / cos theta), slewed at ATC_ACCEL_Y_MAX and
integrated over vehicle time; pulled toward the measured heading with TARGET_TC_S (what the copy cannot know:
the autopilot's own corrections, a lost setpoint) and never more than ArduPilot's own heading-error limit from it
(ap_heading_error_max: AC_AttitudeControl::thrust_heading_rotation_angles, ArduPilot 4.5, moves its target to
min(inv_sqrt_controller(1 / ATC_RAT_YAW_P, ATC_ANG_YAW_P, clip(ATC_ACCEL_Y_MAX / 2, 10, 120 deg/s^2)), 45 deg) from
the body: 45 deg at the shipped ATC_RAT_YAW_P 0.18, 9.0 deg at 1.5). The sent yaw rate
becomes the shaped rate plus k_yaw x (shaped - target): the autopilot's own loop alone closes on the measured
heading, as it does for the attitude output. PX4's offboard body rates go to its rate controller (no target is
integrated): the measured heading stays the feedback there. Heavy vehicle, ArduPilot rates, z settling / the
nominal OS4's offline, before -> after: (10,-10,-10)@90 2.11 -> 1.85, @60 1.80 -> 1.76, (8,-8,-10)@90 1.98 ->
1.82, (-10,10,-10)@120 2.00 -> 1.83, (10,-10,-10) without a turn 1.74 -> 1.53; x/y within +0.12 / -0.19; heading
overshoot up to 3.4 deg (ArduPilot's own yaw loop on the OS4's weak yaw authority: ATC_RAT_YAW_P 0.18 gives a rate
loop of ~2 /s under ATC_ANG_YAW_P 4.5), 0-2 deg before. What this does not cure: a turn faster than the vehicle's
yaw can follow (a larger Izz than quadlink's airframe: the limits above know the vehicle's thrust-to-weight, not its
inertia) winds up the autopilot's own angle loop on its own, with either output.
"""
from __future__ import annotations

import math

from quadlink.core.ops import wrap_angle

YAW_TORQUE_SHARE = 0.08         # of the rotors' full differential yaw range a turn may use
RATE_MAX_RAD_S = math.radians(120.0)
THRUST_TO_WEIGHT_RATIO = (0.25, 10.0)   # the vehicle's thrust-to-weight over the airframe's, as authority_rad_s2 uses it
AIRFRAME_TW_TOLERANCE = 0.05             # ... within this of the airframe's it is the airframe (vehicle_thrust_to_weight)
ACCEL_MIN_RAD_S2 = math.radians(30.0)
K_LINEAR_1_S = 10.0             # the approach's time constant near the target: 1 / K_LINEAR_1_S
PARAM_NAMES = {"px4": ("MC_YAWRATE_MAX",),
               "ardupilot": ("ATC_RATE_Y_MAX", "ATC_ACCEL_Y_MAX", "ATC_RAT_YAW_P", "ATC_ANG_YAW_P")}
# inner-response models (profile.inner_response_model) whose rate input integrates the rates into an attitude target
# that the autopilot's own angle loop holds (ArduPilot input_rate_bf_roll_pitch_yaw); PX4's offboard body rates go
# straight to its rate controller
INTEGRATING_RATE_MODELS = ("ardupilot",)
TARGET_TC_S = 1.0               # HeadingTarget: the estimate is pulled to the measured heading with this time constant
TARGET_ERR_MAX_RAD = math.radians(45.0)   # ArduPilot's largest heading error (AC_ATTITUDE_YAW_MAX_ERROR_ANGLE)
AP_YAW_CTRL_ACCEL_RAD_S2 = (math.radians(10.0), math.radians(120.0))   # AC_ATTITUDE_ACCEL_Y_CONTROLLER_MIN/MAX
AP_YAW_DEFAULTS = {"ATC_RAT_YAW_P": 0.18, "ATC_ANG_YAW_P": 4.5, "ATC_ACCEL_Y_MAX": 27000.0}   # ArduPilot's shipped


def param_names(model: str) -> tuple:
    """The yaw-limit parameters of an autopilot's inner-response model (profile.inner_response_model)."""
    return PARAM_NAMES.get(model, ())


def authority_rad_s2(airframe, thrust_to_weight: float | None = None) -> float:
    """The yaw authority [rad/s^2] of the vehicle flown: the yaw acceleration of all four rotors' full differential
    range, 4 d w_max^2 / Izz = (d / b) T_max / Izz. Of the vehicle, quadlink knows its thrust-to-weight T_max / W
    (the thrust curve's top over the weight, from the hover point it reports: vehiclefit.py, or the line through it),
    not its inertia nor its rotors' torque ratio d / b: those two are taken from the airframe, i.e. the vehicle is
    assumed to have the airframe's d / b and mass-to-inertia ratio m / Izz, and the authority scales with the
    thrust-to-weight. On the airframe itself (its own T_max / W) nothing changes. Measured: the RotorPy hummingbird
    (T / W 10.2, flown on the OS4's 2.0) was turned at 8 % of the OS4's 23.6 rad/s^2 -- 1 % of its own 174 --, a
    135-degree turn taking 2.2 s, the whole step, and its rates output overshot y by 7.9 % there
    (docs/flying-real-vehicles.md). The ratio is bounded to THRUST_TO_WEIGHT_RATIO (a reported hover point of 0.01
    must not promise 50 x the turn)."""
    base = 4.0 * airframe.drag_coeff_N_m_s2 * airframe.omega_max_rad_s ** 2 / airframe.izz_kg_m2
    if thrust_to_weight is None or not math.isfinite(thrust_to_weight) or thrust_to_weight <= 0.0:
        return base
    own = airframe.thrust_max_N / airframe.weight_N
    lo, hi = THRUST_TO_WEIGHT_RATIO
    return base * min(hi, max(lo, thrust_to_weight / own))


def vehicle_thrust_to_weight(airframe, thrust_max_N: float) -> float | None:
    """The vehicle's thrust-to-weight from the top of the thrust curve quadlink flies it with (thrust_max_N, in the
    controller's force units), or None when it is the airframe's within AIRFRAME_TW_TOLERANCE (a hover point
    reported to a few digits, its estimate in flight: the airframe's own vehicle keeps its turn as it was)."""
    own = airframe.thrust_max_N / airframe.weight_N
    tw = thrust_max_N / airframe.weight_N
    if not math.isfinite(tw) or tw <= 0.0 or abs(tw / own - 1.0) <= AIRFRAME_TW_TOLERANCE:
        return None
    return tw


def limits(airframe, values: dict | None = None, thrust_to_weight: float | None = None) -> tuple[float, float, dict]:
    """(rate_max [rad/s], accel_max [rad/s^2], sources) from the airframe, the parameters the autopilot
    reported (`values`: name -> value or None) and the vehicle's thrust-to-weight (authority_rad_s2; None: the
    airframe's)."""
    values = values or {}
    src = {}
    authority = authority_rad_s2(airframe, thrust_to_weight)
    accel = max(ACCEL_MIN_RAD_S2, YAW_TORQUE_SHARE * authority)
    src["accel"] = f"{YAW_TORQUE_SHARE:g} x yaw authority {authority:.1f} rad/s^2" + (
        "" if thrust_to_weight is None else f" (vehicle thrust-to-weight {thrust_to_weight:.2f})")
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
        # rates output to an autopilot that integrates them (ArduPilot): its heading target (HeadingTarget), which
        # the yaw term steers instead of the measured heading; None: the measured heading
        self.target: HeadingTarget | None = None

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


class HeadingTarget:
    """The heading target of an autopilot that integrates the yaw rates it is sent (ArduPilot), as quadlink knows it:
    the rates it sent, slewed at the autopilot's yaw acceleration limit (ATC_ACCEL_Y_MAX with ATC_RATE_FF_ENAB;
    accel_max 0: not slewed) and integrated over the vehicle time between ticks; pulled toward the measured heading
    with the time constant tc_s (what the estimate cannot know: the autopilot's own error clamp, its body-frame
    integration while tilted, a lost setpoint) and never more than err_max from it (the autopilot's clamp)."""

    def __init__(self, accel_max_rad_s2: float = 0.0, tc_s: float = TARGET_TC_S, err_max_rad: float = TARGET_ERR_MAX_RAD):
        for name, v in (("accel_max_rad_s2", accel_max_rad_s2), ("tc_s", tc_s), ("err_max_rad", err_max_rad)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"HeadingTarget {name} must be finite and >= 0, got {v!r}")
        self.accel_max, self.tc, self.err_max = float(accel_max_rad_s2), float(tc_s), float(err_max_rad)
        self.psi = None                # the autopilot's heading target [rad, unwrapped]; None: not started
        self.rate = 0.0                # its (slewed) yaw-rate target
        self.sent = 0.0                # the last yaw rate sent
        self.t = None                  # vehicle time of the last advance

    def reset(self, psi_rad: float, rate_rad_s: float = 0.0) -> None:
        self.psi, self.rate, self.sent, self.t = float(psi_rad), float(rate_rad_s), float(rate_rad_s), None

    def advance(self, t_s: float, psi_rad: float) -> float:
        """Move the estimate to vehicle time t_s; returns wrap(measured - target) after the move."""
        if self.psi is None:
            self.reset(psi_rad)
        dt = 0.0 if self.t is None else min(max(t_s - self.t, 0.0), 1.0)
        self.t = t_s
        if dt > 0.0:
            # the rate target ramps to the sent rate at accel_max (or takes it at once) and is held there
            a, dw = self.accel_max, self.sent - self.rate
            tau = min(abs(dw) / a, dt) if a > 0.0 else 0.0
            w = self.rate + math.copysign(a * tau, dw) if a > 0.0 else self.sent
            self.psi += 0.5 * (self.rate + w) * tau + w * (dt - tau)
            self.rate = w
            if self.tc > 0.0:
                self.psi += wrap_angle(psi_rad - self.psi) * min(1.0, dt / self.tc)
        d = wrap_angle(psi_rad - self.psi)
        if abs(d) > self.err_max:
            self.psi += d - math.copysign(self.err_max, d)
            d = math.copysign(self.err_max, d)
        return d


def ap_heading_error_max(rate_yaw_p: float, ang_yaw_p: float, accel_y_max_rad_s2: float) -> float:
    """ArduPilot's largest heading error between its attitude target and the body [rad] (4.5,
    AC_AttitudeControl::thrust_heading_rotation_angles): the error at which its yaw angle controller (the sqrt
    controller at ATC_ANG_YAW_P with half of ATC_ACCEL_Y_MAX, clipped to 10..120 deg/s^2) asks for the rate error
    1 / ATC_RAT_YAW_P that saturates the yaw output; at most 45 deg, which is also the value with ATC_RAT_YAW_P or
    ATC_ANG_YAW_P at 0 (ArduPilot then applies no limit; 45 deg bounds what quadlink's copy may assume)."""
    if not (rate_yaw_p > 0.0 and ang_yaw_p > 0.0):
        return TARGET_ERR_MAX_RAD
    lo, hi = AP_YAW_CTRL_ACCEL_RAD_S2
    a = min(max(accel_y_max_rad_s2 / 2.0, lo), hi)
    out = 1.0 / rate_yaw_p                                   # the rate error that saturates the yaw output
    if out < a / ang_yaw_p:                                  # inv_sqrt_controller: linear region
        err = out / ang_yaw_p
    else:
        err = 0.5 * a / (ang_yaw_p * ang_yaw_p) + out * out / (2.0 * a)
    return min(err, TARGET_ERR_MAX_RAD)


def target_for(values: dict | None = None) -> HeadingTarget:
    """The HeadingTarget of an ArduPilot from the parameters it reported (`values`: name -> value or None; missing:
    its defaults): the rate target slews at ATC_ACCEL_Y_MAX (cdeg/s^2) when ATC_RATE_FF_ENAB is on, else jumps; it
    stays within ap_heading_error_max(ATC_RAT_YAW_P, ATC_ANG_YAW_P, ATC_ACCEL_Y_MAX) of the measured heading."""
    values = values or {}

    def num(name, default):
        v = values.get(name)
        try:
            f = float(v) if v is not None else default
        except (TypeError, ValueError):
            return default
        return f if math.isfinite(f) else default
    ff = num("ATC_RATE_FF_ENAB", 1.0) >= 0.5
    acc = max(num("ATC_ACCEL_Y_MAX", AP_YAW_DEFAULTS["ATC_ACCEL_Y_MAX"]), 0.0)
    err_max = ap_heading_error_max(num("ATC_RAT_YAW_P", AP_YAW_DEFAULTS["ATC_RAT_YAW_P"]),
                                   num("ATC_ANG_YAW_P", AP_YAW_DEFAULTS["ATC_ANG_YAW_P"]), math.radians(acc / 100.0))
    return HeadingTarget(math.radians(acc / 100.0) if ff else 0.0, err_max_rad=err_max)


def target_offset(ctl, t_s: float, psi_rad: float) -> float:
    """wrap(measured - estimated autopilot target) at t_s for the rates output's yaw term (tick.py), 0.0 when no
    HeadingTarget is installed (the yaw error is then the measured one)."""
    tg = getattr(getattr(ctl, "filt_psi", None), "target", None)
    return 0.0 if tg is None else tg.advance(t_s, psi_rad)


def record_sent(ctl, rates_rad_s, phi_rad: float, theta_rad: float) -> None:
    """The body rates (p, q, r) that went out this tick, at the measured tilt: the autopilot rotates its target by
    them in the body frame, so its heading turns at the Euler rate (q sin phi + r cos phi) / cos theta (integrated
    into the HeadingTarget from the next advance)."""
    tg = getattr(getattr(ctl, "filt_psi", None), "target", None)
    if tg is not None:
        c = max(math.cos(theta_rad), 0.1)
        tg.sent = (rates_rad_s[1] * math.sin(phi_rad) + rates_rad_s[2] * math.cos(phi_rad)) / c


def restart_heading(ctl, state) -> None:
    """After the controller restarted at the model 12-list `state` (a step or leg start, the resume after a stall:
    offboard/loop.restart), a shaped heading (YawShaper as ctl.filt_psi) restarts at the measured heading *and
    yaw rate* (state[4], state[5]; capped at rate_max), not at rest: the controller's start() resets the filter
    with the heading only, so a vehicle turning at r when quadlink froze was sent a heading that stopped at once
    (a rate step of -r the autopilot flies at its own yaw limits) and then started the turn again."""
    fp = getattr(ctl, "filt_psi", None)
    if isinstance(fp, YawShaper):
        fp.reset(state[4], state[5])
        if fp.target is not None:
            fp.target.reset(state[4], state[5])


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
            if fp.target is not None:          # ArduPilot keeps its yaw target at the heading while landed
                fp.target.reset(fp.r)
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
