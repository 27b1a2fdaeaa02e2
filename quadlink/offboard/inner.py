"""What sits between quadlink's setpoint and the rotors (issue 14 item 4): the autopilot's attitude / rate
response, its thrust curve, and how the position loop accounts for them.

`InnerResponse` -- first-order time constants of the autopilot's inner loops, from the parameters it reports:

  PX4 (mc_att_control: rate_sp = P * attitude error, yaw weighted; mc_rate_control: PID + K on normalized
  torque)           tau_att = 1 / MC_ROLL_P (MC_PITCH_P), tau_yaw = 1 / MC_YAW_P,
                    tau_rate = 1 / (MC_ROLLRATE_K * MC_ROLLRATE_P * torque_max / I_xx)   (bounded 10..100 ms)
  ArduPilot (AC_AttitudeControl: the target follows the input through the ATC_INPUT_TC shaping and the rate
  feed-forward flies the shaped target, ATC_ANG_*_P corrects the rest)
                    tau_att = ATC_INPUT_TC + 1 / (4 ATC_ANG_RLL_P) with ATC_RATE_FF_ENAB, else 1 / ATC_ANG_RLL_P;
                    tau_rate = 1 / (ATC_RAT_RLL_P * torque_max / I_xx)
  bundled twin (`sim-vehicle --inner-loop paper`: the paper's attitude SMC behind a critically damped command
  filter of SMC_ATT_WN) tau_att = 2 / SMC_ATT_WN.
  Missing parameters fall back to the autopilots' shipped defaults (PX4 6.5 / 2.8 / 0.15, ArduPilot 0.15 s,
  4.5, 0.135); each value says where it came from (`sources`).

`reference_lag_s(output)` is what the position loop must allow for: quadlink's own attitude command filter
(2 / attitude_filter_wn) plus the autopilot's attitude response (attitude output), or plus the rate loop (rates
output: the command's own rates are fed forward, so the vehicle follows the filtered command through the rate loop
alone). `reaction_lag_s(output)` is how long a correction takes to reach the vehicle after a freeze of quadlink (the
freeze guard's reaction lag): for the rates output it adds quadlink's attitude-to-rate gain 1/k_att, the rate at
which the tilt error a held rate left decays. `LaggedReference` wraps the controller's
step shapers so that the feedback terms track the reference *delayed by that lag* while the reference
acceleration is fed forward undelayed: the vehicle's acceleration is the commanded one ~lag later, so it
follows r(t - lag) exactly when nothing disturbs it, instead of lagging a reference that does not know about
the inner loop (which is what overshoots). The flight then takes `lag` longer; the feedback loop is unchanged.

`ThrustMap`, `HoverEstimator` (normalized thrust setpoint <-> force through the autopilot's output stage and the
motors, and its in-flight correction) live in thrustmap.py and are re-exported here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from quadlink.offboard.thrustmap import HoverEstimator, ThrustMap  # noqa: F401  (thrustmap.py; re-exported)

TAU_RATE_BOUNDS_S = (0.01, 0.1)

PX4_DEFAULTS = {"MC_ROLL_P": 6.5, "MC_PITCH_P": 6.5, "MC_YAW_P": 2.8, "MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_K": 1.0,
                "THR_MDL_FAC": 0.0}
AP_DEFAULTS = {"ATC_INPUT_TC": 0.15, "ATC_ANG_RLL_P": 4.5, "ATC_ANG_YAW_P": 4.5, "ATC_RAT_RLL_P": 0.135,
               "ATC_RATE_FF_ENAB": 1.0, "MOT_THST_EXPO": 0.65, "ATC_ACCEL_R_MAX": 110000.0}
LARGE_TILT_RAD = 0.3          # a typical tilt change of a step (17 deg), for the acceleration-limit lag
PX4_NAMES = tuple(PX4_DEFAULTS)
AP_NAMES = tuple(AP_DEFAULTS) + ("ATC_ANGLE_BOOST", "MOT_SPIN_MIN", "MOT_SPIN_MAX")   # the last two: thrustmap.py
TWIN_NAMES = ("SMC_ATT_WN",)
# a plant with its own low-level controllers (sim-vehicle --physics rotorpy) reports their gains instead of an
# autopilot's (sim_vehicle.params.ROTORPY_PARAMS): attitude PD on SO(3) (w' = -kp e_R - kd w) and rate P
# (w' = -k_w (w - w_cmd)) -> tau_att = kd / kp (the PD's equivalent first-order lag, 2 zeta / wn), tau_rate = 1 / k_w
ROTORPY_NAMES = ("RPY_KP_ATT", "RPY_KD_ATT", "RPY_K_W")


@dataclass(frozen=True)
class InnerResponse:
    tau_att_s: float = 0.15          # roll/pitch attitude response to an attitude setpoint
    tau_yaw_s: float = 0.36
    tau_rate_s: float = 0.03         # body-rate response to a rate setpoint
    tau_thrust_s: float = 0.02       # collective thrust response (motors)
    extra_large_s: float = 0.0       # more lag for large tilt changes (ArduPilot's ATC_ACCEL_*_MAX shaping)
    kind: str = "default"
    sources: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("tau_att_s", "tau_yaw_s", "tau_rate_s", "tau_thrust_s", "extra_large_s"):
            v = getattr(self, name)
            lo_ok = v >= 0.0 if name == "extra_large_s" else v > 0.0
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo_ok and v <= 2.0):
                raise ValueError(f"{name} must be in (0, 2] s, got {v!r}")
        if not isinstance(self.kind, str):
            raise ValueError(f"kind must be a string, got {self.kind!r}")

    def as_dict(self) -> dict:
        return {"kind": self.kind, "tau_att_s": self.tau_att_s, "tau_yaw_s": self.tau_yaw_s,
                "tau_rate_s": self.tau_rate_s, "tau_thrust_s": self.tau_thrust_s, "sources": dict(self.sources)}


def _bounded_rate_tau(k_total: float, torque_max_N_m: float, inertia_kg_m2: float) -> float:
    lo, hi = TAU_RATE_BOUNDS_S
    if k_total <= 0 or torque_max_N_m <= 0:
        return hi
    return min(hi, max(lo, inertia_kg_m2 / (k_total * torque_max_N_m)))


def response_from_params(model: str, values: dict, airframe) -> InnerResponse:
    """InnerResponse from the parameters the vehicle reported (`values`: name -> value, missing = default).

    `model` is the autopilot profile's inner_response_model ("px4", "ardupilot"; "twin" for the bundled paper
    inner loop; anything else: the generic defaults)."""
    tq, ixx = airframe.torque_max_roll_N_m, airframe.ixx_kg_m2
    motor = max(airframe.motor_tau_s, 0.01)
    src = {}

    def get(name, defaults):
        if values.get(name) is not None:
            src[name] = "vehicle"
            return float(values[name])
        src[name] = "default"
        return float(defaults[name])

    values = {k: v for k, v in values.items() if v is not None and math.isfinite(float(v))}   # NaN: not reported
    if values.get("RPY_KP_ATT") is not None and values.get("RPY_KD_ATT") is not None:
        kp, kd = float(values["RPY_KP_ATT"]), float(values["RPY_KD_ATT"])
        kw = float(values.get("RPY_K_W") or 0.0)
        src.update({n: "vehicle" for n in ROTORPY_NAMES if values.get(n) is not None})
        ta = min(2.0, max(0.005, kd / kp)) if kp > 0 else 2.0
        return _bounded(tau_att_s=ta, tau_yaw_s=ta, tau_rate_s=min(2.0, 1.0 / kw) if kw > 0.5 else 2.0,
                        tau_thrust_s=motor, kind="rotorpy", sources=src)
    if model == "twin" or (values.get("SMC_ATT_WN") is not None and all(values.get(n) is None for n in
                                                                            PX4_NAMES + AP_NAMES)):
        wn = get("SMC_ATT_WN", {"SMC_ATT_WN": 25.0}) or 25.0
        return _bounded(tau_att_s=2.0 / wn, tau_yaw_s=2.0 / wn, tau_rate_s=0.02, tau_thrust_s=motor,
                        kind="paper twin", sources=src)
    if model not in MODEL_PARAMS:
        return InnerResponse(tau_thrust_s=motor, kind="generic (defaults)", sources=src)
    if model == "px4":
        p, py = get("MC_ROLL_P", PX4_DEFAULTS), get("MC_YAW_P", PX4_DEFAULTS)
        get("MC_PITCH_P", PX4_DEFAULTS)
        kr = get("MC_ROLLRATE_K", PX4_DEFAULTS) * get("MC_ROLLRATE_P", PX4_DEFAULTS)
        tr = _bounded_rate_tau(kr, tq, ixx)
        return _bounded(tau_att_s=1.0 / max(p, 0.5), tau_yaw_s=1.0 / max(py, 0.5), tau_rate_s=tr,
                        tau_thrust_s=motor, kind="px4", sources=src)
    tc = get("ATC_INPUT_TC", AP_DEFAULTS)
    kp, kpy = get("ATC_ANG_RLL_P", AP_DEFAULTS), get("ATC_ANG_YAW_P", AP_DEFAULTS)
    ff = get("ATC_RATE_FF_ENAB", AP_DEFAULTS)
    tr = _bounded_rate_tau(get("ATC_RAT_RLL_P", AP_DEFAULTS), tq, ixx)
    if ff:
        # the target follows the input through sqrt_controller(error, 1 / ATC_INPUT_TC, ATC_ACCEL_R_MAX): linear
        # (a first-order lag of ATC_INPUT_TC) for errors below its linear_dist ATC_ACCEL_R_MAX ATC_INPUT_TC^2
        # (0.43 rad with the defaults); the rate feed-forward flies the target and the angle P only corrects what
        # is left, so the vehicle follows the target closely: tau_att = ATC_INPUT_TC for roll/pitch. Measured on the
        # bundled ArduPilot (filtered command -> attitude in the matrix steps): 0.15-0.16 s, as PX4's 0.15 s
        # (docs/history/flying-real-vehicles-sessions.md 11.6; before: ATC_INPUT_TC + 1 / (4 ATC_ANG_RLL_P) + 0.125 s = 0.33 s).
        # Yaw keeps its 1 / (4 ATC_ANG_YAW_P): not re-measured.
        # (ATC_INPUT_TC 0 = no input shaping: the vehicle then follows its rate loop, not in zero time)
        ta, ty = max(tc, tr), max(tc, tr) + 1.0 / (4.0 * max(kpy, 0.5))
    else:
        ta, ty = 1.0 / max(kp, 0.5), 1.0 / max(kpy, 0.5)
    # beyond the linear region the shaping's acceleration limit slows a tilt change d by about
    # sqrt((d - linear_dist) / a_max): none for a step's typical tilt change with the defaults
    acc = math.radians(get("ATC_ACCEL_R_MAX", AP_DEFAULTS) / 100.0)
    lin = acc * tc * tc
    extra = math.sqrt(max(LARGE_TILT_RAD - lin, 0.0) / acc) if ff and acc > 0 else 0.0
    return _bounded(tau_att_s=ta, tau_yaw_s=ty, tau_rate_s=tr, tau_thrust_s=motor, extra_large_s=extra,
                    kind="ardupilot", sources=src)


TAU_MIN_S, TAU_MAX_S = 0.005, 2.0     # what a parameter the vehicle reports can make of a time constant


def _bounded(**kw) -> InnerResponse:
    """InnerResponse with every time constant within [TAU_MIN_S, TAU_MAX_S] (extra_large_s within [0, TAU_MAX_S]):
    a vehicle's finite but odd parameters (ArduPilot ATC_INPUT_TC 0 or 1e30, ATC_ACCEL_R_MAX 1e-30, SMC_ATT_WN -3)
    were 'internal error in phase configure: ValueError: tau_att_s must be in (0, 2] s'."""
    for k in ("tau_att_s", "tau_yaw_s", "tau_rate_s", "tau_thrust_s"):
        kw[k] = min(TAU_MAX_S, max(TAU_MIN_S, kw[k]))
    if "extra_large_s" in kw:
        kw["extra_large_s"] = min(TAU_MAX_S, max(0.0, kw["extra_large_s"]))
    return InnerResponse(**kw)


MODEL_PARAMS = {"px4": PX4_NAMES, "ardupilot": AP_NAMES}     # the response models and the parameters they read


def param_names(model: str) -> tuple:
    return MODEL_PARAMS.get(model, ()) + TWIN_NAMES + ROTORPY_NAMES


def reference_lag_s(resp: InnerResponse, output: str, filter_wn_rad_s: float, k_att_1_s: float,
                    large: bool = False) -> float:
    """Lag between the position loop's attitude command and the vehicle's attitude [s]; large: for the tilt
    changes of a step (the reference's timing), else small-signal (the feedback loop near the target)."""
    f = 2.0 / filter_wn_rad_s               # quadlink's critically damped command filter
    if output == "attitude":
        return f + resp.tau_att_s + (resp.extra_large_s if large else 0.0)
    if output == "rates":
        # the rates sent are the filtered command's own rates plus k_att x the error (tick.py): the vehicle follows
        # the command through the rate loop alone (measured 0.02-0.04 s from the filtered command to the attitude on
        # both personalities near the target, 0.03-0.08 s in a step), so the lag is f + tau_rate, small-signal (the x/y
        # gains' phase margin) and for a step's tilt changes (the reference's timing) alike. 1 / k_att is how fast an
        # *error* decays, not part of the feed-forward's path: with the reference delayed by f + 1 / k_att + tau_rate
        # (0.30 s PX4, as until session 9) the vehicle's horizontal acceleration led its delayed reference's by
        # 0.10-0.19 s (PX4; ArduPilot 0.03-0.14 s), the feedback held it back and the step ended on a tail: x/y
        # trailed r(t - lag) by 40-84 ms where the attitude output's 4-16 ms (docs/flying-real-vehicles.md 11, G9S).
        # The freeze guard's reaction keeps 1 / k_att (reaction_lag_s)
        return f + resp.tau_rate_s + (resp.extra_large_s if large else 0.0)
    return 0.0


def reaction_lag_s(resp: InnerResponse, output: str, filter_wn_rad_s: float, k_att_1_s: float) -> float:
    """How long after a freeze of quadlink its correction reaches the vehicle's tilt [s] (the freeze guard's x/y
    reaction lag, offboard/phases.make_freeze_governor): the reference's lag for the attitude output; for the rates
    output + 1 / k_att, the rate at which the tilt error a held rate left decays once quadlink steers again (the rate
    loop alone there: a 0.6 s freeze at 0.2 of PX4's rates (3, -2, -4), real time, ended 1.49 m off the path, not 0.93;
    docs/history/flying-real-vehicles-sessions.md 11.7)."""
    lag = reference_lag_s(resp, output, filter_wn_rad_s, k_att_1_s, large=True)
    return lag + 1.0 / k_att_1_s if output == "rates" else lag


PHASE_MARGIN_RAD = math.radians(35.0)


def bandwidth_scale(alpha_1_s: float, k_1_s: float, lag_s: float, pm_rad: float = PHASE_MARGIN_RAD) -> float:
    """Factor (<= 1) on the position loop's alpha and k so that the loop keeps `pm_rad` of phase margin with a
    delay of lag_s. Near the target the backstepping-SMC law is a PD on the error, a = kd e' + kp e with
    kd = alpha + k, kp = alpha k, acting on a double integrator: L(s) = (kd s + kp) / s^2 e^(-s lag). Scaling
    alpha and k by sigma scales the crossover by sigma and leaves the PD phase atan(kd w / kp) unchanged, so
    PM = atan(kd w_c / kp) - sigma w_c lag; solve for sigma. Floats, or (N,) arrays of gains (a batch)."""
    kd, kp = alpha_1_s + k_1_s, alpha_1_s * k_1_s
    if not isinstance(kd, float | int):
        import numpy as np
        kd, kp = np.asarray(kd, dtype=float), np.asarray(kp, dtype=float)
        if lag_s <= 0:
            return np.ones_like(kd)
        wc = np.sqrt((kd * kd + np.sqrt(kd ** 4 + 4.0 * kp * kp)) / 2.0)
        room = np.arctan2(kd * wc, kp) - pm_rad
        return np.where((room <= 0) | (kp <= 0), np.where(kp <= 0, 1.0, 0.25),
                        np.clip(room / (wc * lag_s), 0.25, 1.0))
    if lag_s <= 0 or kp <= 0:
        return 1.0
    w2 = (kd * kd + math.sqrt(kd ** 4 + 4.0 * kp * kp)) / 2.0     # |kd j w + kp| = w^2
    wc = math.sqrt(w2)
    room = math.atan2(kd * wc, kp) - pm_rad
    if room <= 0:
        return 0.25
    return max(0.25, min(1.0, room / (wc * lag_s)))


K_ATT_MAX_1_S = 6.5           # rates output: our attitude P gain at most this (PX4's MC_ROLL_P default) ...
K_YAW_MAX_1_S = 2.8           # ... and MC_YAW_P for yaw


@dataclass(frozen=True)
class Adaptation:
    """What adapt_outer_loop did to a controller (figures for the log and metrics.json)."""
    k_att_1_s: float             # rates output: quadlink's attitude P gain (attitude output: eq (25)'s alpha)
    k_yaw_1_s: float
    reference_lag_s: float = 0.0  # the x/y and z references are delayed by this (0: not wrapped)
    xy_gain_scale: float = 1.0    # sigma on the x/y loop's alpha and k (bandwidth_scale)
    reaction_lag_s: float = 0.0   # the freeze guard's reaction lag (reaction_lag_s; 0: not modelled)


Z_LAG_SHARE = 0.5             # z_lag="step": share of the x/y lag the z reference is delayed by in a step that moves ...
Z_LAG_FULL_XY_M = 1.0         # ... at least this far horizontally (less: proportionally less; a vertical step: none)


def z_lag_share(d_xy_m: float) -> float:
    """Share of the x/y reference lag the z reference is delayed by in a step that moves d_xy_m horizontally
    (z_lag="step"). The delay makes the tilt meet the vertical force of the same reference instant (the thrust
    acts at once, the tilt a lag later); that matters in proportion to the tilt, i.e. to the horizontal move, and
    the delay costs the step that much z settling and lift-off: a vertical step needs none, half the lag keeps the
    x/y figures of the whole lag (measured: docs/history/flying-real-vehicles-sessions.md 11.4)."""
    return Z_LAG_SHARE * min(1.0, max(d_xy_m, 0.0) / Z_LAG_FULL_XY_M)


def adapt_outer_loop(ctl, gains, resp: InnerResponse, output: str, *, model: bool = True,
                     z_lag: str = "full") -> Adaptation:
    """Fit the SMC cascade `ctl` (built for `output` attitude or rates with the SMC `gains`, floats or a
    batch's per-vehicle Stacked) to the autopilot's inner response:
    quadlink's attitude P gain for the rates output, the lagged references and the x/y bandwidth limit
    (module docstring). The one place this happens: `quadlink fly` (offboard/compensate.py) and the offline
    model of a flight through an inner loop (quadlink/sim/innerlag.py) both call it. model=False: only the
    gains (the paper's attitude loop assumed, --inner-model off). z_lag "full": the z reference is delayed by the
    whole x/y lag (the offline model, quadlink/sim/innerlag.py); "step": by z_lag_share of it, chosen at each
    new target from its horizontal distance (a flight; floats only)."""
    g = gains
    if resp.kind == "paper twin":
        k_att, k_yaw = g.alpha_roll_1_s, g.alpha_yaw_1_s           # eq (25) as designed for the twin
    else:
        k_att = min(K_ATT_MAX_1_S, 1.0 / (2.0 * resp.tau_rate_s))   # damping ~0.7 on a first-order rate loop
        k_yaw = min(K_YAW_MAX_1_S, k_att)
    if not model or not hasattr(ctl, "shape_xy"):                   # the SMC's shaped references (not the PID)
        return Adaptation(k_att, k_yaw)
    lag = reference_lag_s(resp, output, g.attitude_filter_wn_rad_s, k_att, large=True)
    lag_small = reference_lag_s(resp, output, g.attitude_filter_wn_rad_s, k_att)
    ctl.shape_xy = LaggedReference(ctl.shape_xy, lag, ctl.dt, 2)
    # z: the thrust acts at once, the tilt ~lag later: the whole z reference (feed-forward too) is delayed
    # by the lag, so that at every moment both axes fly the reference of the same instant; the tilt is
    # computed for the vertical force of when it will be reached (lead_accel_m_s2, controller.py)
    ctl.shape_z = LaggedReference(ctl.shape_z, lag, ctl.dt, 1, accel_lag_s=lag - resp.tau_thrust_s)
    if z_lag == "step":
        ctl.shape_z.__dict__["_per_target"] = (ctl, lag, resp.tau_thrust_s)
    elif z_lag != "full":
        raise ValueError(f"z_lag must be 'full' or 'step', got {z_lag!r}")
    # the x/y feedback loop sees the whole lag: keep its phase margin (bandwidth limit)
    sigma = bandwidth_scale(g.alpha_xy_1_s, g.k_linear_xy_1_s, lag_small)
    if (sigma < 1.0) if isinstance(sigma, float) else bool((sigma < 1.0).any()):
        ctl.gains = scaled(g, alpha_xy_1_s=sigma, k_linear_xy_1_s=sigma)
    return Adaptation(k_att, k_yaw, lag, sigma, reaction_lag_s(resp, output, g.attitude_filter_wn_rad_s, k_att))


def scaled(g, **factors):
    """Gains (or a batch's Stacked gains) with the named fields multiplied by the factors."""
    if hasattr(g, "replace"):
        return g.replace(**{k: getattr(g, k) * f for k, f in factors.items()})
    from quadlink.sim.batch import replace_columns
    return replace_columns(g, **{k: getattr(g, k) * f for k, f in factors.items()})


class _Delay:
    """Fixed delay of n ticks of two values (r, v); n = 0 is a pass-through."""

    def __init__(self, n: int):
        self.n = max(0, int(n))
        self.buf = None
        self.i = 0

    def reset(self, r, v):
        self.buf = [(r, v)] * self.n if self.n else None
        self.i = 0

    def step(self, r, v):
        if not self.n:
            return r, v
        b = self.buf
        old = b[self.i]
        b[self.i] = (r, v)
        self.i = (self.i + 1) % self.n
        return old


class LaggedReference:
    """Wraps a controller's StepShaper (axes=1) or PlanarShaper (axes=2): step() returns (r, v) delayed by
    lag_s and the acceleration undelayed; every other attribute is the wrapped shaper's."""

    def __init__(self, shaper, lag_s: float, dt: float, axes: int, *, accel_lag_s: float = 0.0):
        self.__dict__["_s"] = shaper
        self.__dict__["_axes"] = axes
        self.__dict__["_d"] = [_Delay(round(lag_s / dt)) for _ in range(axes)]
        self.__dict__["_da"] = _Delay(round(accel_lag_s / dt)) if axes == 1 else None
        self.__dict__["lag_s"] = round(lag_s / dt) * dt
        self.__dict__["lead_accel_m_s2"] = 0.0      # the undelayed reference acceleration of the last step
        self.__dict__["lead_xy"] = (0.0, 0.0, 0.0, 0.0)  # x/y: the undelayed (rx, vx, ry, vy) of the last step
        self.__dict__["_per_target"] = None         # z_lag="step": (ctl, full lag, thrust lag)
        self.__dict__["_lag_target"] = None         # the target the current z delay was chosen for
        self.__dict__["_rest"] = (0.0, 0.0)         # (r, v) of the last reset

    def __getattr__(self, name):
        return getattr(self.__dict__["_s"], name)

    def stages(self):
        """(the wrapped shaper, its (r, v) delay lines, the acceleration delay line or None): the buffers
        offboard/preroll.py fills after a stall, read here rather than through the instance's __dict__."""
        return self._s, self._d, self._da

    def __setattr__(self, name, value):
        setattr(self.__dict__["_s"], name, value)

    def reset(self, *a):
        self._s.reset(*a)
        if self._axes == 1:
            self.__dict__["_rest"] = (a[0], a[1] if len(a) > 1 else 0.0)
            self._d[0].reset(a[0], a[1] if len(a) > 1 else 0.0)
            self._da.reset(0.0, 0.0)
            self.__dict__["lead_accel_m_s2"] = 0.0
        else:
            vx = a[2] if len(a) > 2 else 0.0
            vy = a[3] if len(a) > 3 else 0.0
            self._d[0].reset(a[0], vx)
            self._d[1].reset(a[1], vy)

    def _choose_z_lag(self) -> None:
        """z_lag="step", at a new target (a step or leg start: the controller was just reset, its delay lines hold
        the reset point): delay z by z_lag_share(horizontal distance) of the full lag. A restart toward the same
        target (after a stall: freeze.recover has filled the delay lines) keeps the delay."""
        ctl, lag, tau_thrust = self._per_target
        tgt = tuple(ctl.target)
        if tgt == self._lag_target:
            return
        self.__dict__["_lag_target"] = tgt
        sxy = ctl.shape_xy
        zl = lag * z_lag_share(math.hypot(tgt[0] - sxy.rx, tgt[1] - sxy.ry))
        dt = self._s.dt
        r, v = self._rest
        self.__dict__["_d"] = [_Delay(round(zl / dt))]
        self.__dict__["_da"] = _Delay(round(max(zl - tau_thrust, 0.0) / dt))
        self._d[0].reset(r, v)
        self._da.reset(0.0, 0.0)
        self.__dict__["lag_s"] = round(zl / dt) * dt

    def step(self, *a):
        if self._per_target is not None:
            self._choose_z_lag()
        out = self._s.step(*a)
        if self._axes == 1:
            r, v = self._d[0].step(out[0], out[1])
            self.__dict__["lead_accel_m_s2"] = out[2]
            acc, _ = self._da.step(out[2], 0.0)
            return r, v, acc
        self.__dict__["lead_xy"] = (out[0], out[1], out[3], out[4])   # read by offboard/lagpredict.py
        rx, vx = self._d[0].step(out[0], out[1])
        ry, vy = self._d[1].step(out[3], out[4])
        return rx, vx, out[2], ry, vy, out[5]

