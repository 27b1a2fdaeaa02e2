"""Wiring of the control clock (clock.py), latency compensation (predict.py) and the inner-loop model
(inner.py) into a Flight, so flight.py only calls three functions:

    init(flight)                    attributes with their defaults (Flight.__init__)
    configure(flight, t_max_N)      read the autopilot's inner-loop parameters, build the response model,
                                    the thrust map, the hover estimator, the predictor; wrap the controller's
                                    reference shapers with the inner-loop lag (phase `configure`)
    choose_clock(flight)            frames (lockstep bundled vehicle) or wall (everything else), after the
                                    first telemetry
    stats(flight) -> dict           figures for metrics.json
"""
from __future__ import annotations

import dataclasses
import math
import os

from quadlink.core.model import N_STATE, Z
from quadlink.link import mavlink
from quadlink.offboard import clockprobe, inner, lagpredict, ratecmd, vehiclefit, yaw
from quadlink.offboard.clock import TickSchedule, TickWatchdog, VehicleClock
from quadlink.offboard.clockprobe import LOCKSTEP_PROBE_S
from quadlink.offboard.liftoff import LiftoffGuard
from quadlink.offboard.delayest import DelayEstimator
from quadlink.offboard.predict import Predictor

CLOCKS = ("auto", "frames", "wall")
INNER_MODELS = ("auto", "off")
MIN_INTERVAL_SAMPLES = 5      # a telemetry interval is measured over at least this many samples (sample_interval_s)
RTT_LAG_FRACTION = 1.0        # the share of the round trip the z slope bound counts as lag (z_switch_for_link)
RTT_COUNTED_MAX_S = 0.2       # ... at most this much of it (the predictor's own cap on the round trip, loop._wall_tick)
DELAY_ABOVE_START_M = 0.3     # fly --estimator-latency-ms auto learns this far above the leg's start (or in the air)
DELAY_SAY_S = 0.01            # ... and reports its estimate again when it moved this much [s]


def init(f) -> None:
    cfg = f.cfg
    f.wall_clocked = False
    f.vclock = VehicleClock()
    f.sched = TickSchedule(cfg.rate_hz)
    f.watchdog = TickWatchdog(cfg.rate_hz, min_ratio=cfg.min_tick_ratio)
    f.backlog_s = 0.05
    f.n_backlog_skips = 0
    f.n_stalls = 0
    f.max_stall_s = 0.0
    f._last_tick_t = None
    f._stall_seen = None
    f._pstate = [0.0] * N_STATE
    f.response = inner.InnerResponse()
    f.predictor = Predictor(f.response, f.airframe.mass_kg, f.airframe.gravity_m_s2, cfg.output, cfg.estimator_latency_s)
    f.delay_est = None             # fly --estimator-latency-ms auto: the delay identified in flight (delayest.py)
    f._delay_said = None           # the estimate last reported [s]
    f.tmap = None
    f.motor_factor = None          # the motors' k fitted to the hover point (thrustmap.force_curve), None: a line
    f.thrust_source = None         # where the thrust curve came from (vehiclefit.thrust_curve)
    f.hover_est = None
    f.reference_lag_s = 0.0
    f.reaction_lag_s = 0.0         # the freeze guard's x/y reaction lag (inner.reaction_lag_s; phases.py)
    f.autopilot_boosts = False     # the autopilot divides the thrust setpoint by cos(lean) (ATC_ANGLE_BOOST)
    f.xy_gain_scale = 1.0
    f.k_att = f.gains.alpha_roll_1_s
    f.k_yaw = f.gains.alpha_yaw_1_s
    f.yaw_limits = None            # (rate [rad/s], accel [rad/s^2]) of the shaped heading (yaw.py)
    f.rate_inv = None              # rates output to a known P rate loop (RotorPy): ratecmd.RateLoopInversion
    f.xy_pred = None               # --xy-predictor: the x/y feedback on the state predicted over the lag (lagpredict.py)
    f.thrust_lag = (0.0, "airframe")   # the vehicle's motor lag [s] and its source (inner.thrust_lag_s)
    f.z_switch_from = None         # k_switch_z before z_switch_for_lag lowered it (None: not lowered)
    f.link_rtt_s = None            # wall clock: the round trip the z slope bound counted [s] (z_switch_for_link)
    f.link_sample_interval_s = None  # wall clock: the telemetry's mean sample interval [s], vehicle time (z_switch_for_link)
    f.liftoff_z = None             # a step started on the ground: height of lift-off (loop._start_step) ...
    f.liftoff = LiftoffGuard()     # ... below it, a vehicle left behind by its z reference restarts it (liftoff.py)
    f.ground_tilt = (0.0, 0.0)     # ... and until then the (roll, pitch) target the rates sent integrate to


def _read_many(f, names, timeout_s: float = 1.5, rounds: int = 3) -> dict:
    """PARAM_REQUEST_READ for all names at once; {name: value or None}.

    PX4 and ArduPilot never answer a request for a name they do not have, and answer requests in the order they
    arrive. So once a name is answered, the unanswered ones are asked again, followed by a probe (an answered
    name): the probe's answer back without theirs is one round in which the vehicle saw them and said nothing. A
    name is missing after `rounds` such rounds (a request or answer lost on the link costs a round, not the
    verdict; a stalled vehicle delays the probe too). timeout_s bounds it all; no answer at all: all missing.
    Before, every read waited the full timeout_s for the names the vehicle's personality does not have."""
    p = f.params
    reqs = {n: p.read(n, f.clock()) for n in names}
    probe: list = [None, 0]                # [the probe's request, rounds done]

    def settled() -> bool:
        pending = [n for n, r in reqs.items() if not r.done]
        if not pending:
            return True
        if probe[0] is not None and not probe[0].done:
            return False
        if probe[0] is not None:
            probe[1] += 1
        if probe[1] >= rounds:
            return True
        answered = [n for n, r in reqs.items() if r.done and not r.timed_out]
        if not answered:
            return False
        now = f.clock()
        for n in pending:
            reqs[n] = p.read(n, now)
        probe[0] = p.read(answered[0], now)
        return False
    try:
        f._spin(settled, timeout_s, "read the inner-loop parameters")
    except Exception:                      # noqa: BLE001 - missing parameters are defaults, not an error
        pass
    for n, r in reqs.items():              # do not leave unanswered requests retrying forever
        if not r.done:
            p.pending.pop(n, None)
    if probe[0] is not None and not probe[0].done:
        p.pending.pop(probe[0].name, None)
    return {n: (r.value if r.done and not r.timed_out else None) for n, r in reqs.items()}


def configure(f, t_max_N: float) -> None:
    cfg, v = f.cfg, f.vehicle
    if cfg.output == "actuator":
        return
    hover_u = f.airframe.weight_N / t_max_N
    model = v.profile.inner_response_model or "other"
    values = {}
    if cfg.inner_model != "off":
        values = _read_many(f, inner.param_names(model) + ("SMC_ALPHA_ROLL", "SMC_KLIN_ROLL") + yaw.param_names(model)
                            + vehiclefit.THRUST_LAG_PARAMS)
    resp = inner.response_from_params(model, values, f.airframe)
    # ArduPilot's GUIDED applies its angle boost to a thrust target too (set_throttle_out(thrust, true, ...));
    # the bundled twin's paper inner loop does not (it has no ATC_ANGLE_BOOST)
    f.autopilot_boosts = v.profile.thrust_target_boosted_by_lean and resp.kind not in ("paper twin", "rotorpy") and \
        (values.get("ATC_ANGLE_BOOST") is None or float(values["ATC_ANGLE_BOOST"]) >= 0.5)
    if resp.kind == "paper twin" and values.get("SMC_ALPHA_ROLL") is not None:
        a, k = float(values["SMC_ALPHA_ROLL"]), float(values.get("SMC_KLIN_ROLL") or 2.0)
        resp = dataclasses.replace(resp, tau_rate_s=1.0 / max(a + k, 0.5))
    f.response = resp
    f.predictor = Predictor(resp, f.airframe.mass_kg, f.airframe.gravity_m_s2, cfg.output, cfg.estimator_latency_s)
    if cfg.estimator_latency_auto:
        f.delay_est = DelayEstimator(f.predictor, cfg.estimator_latency_s)
    # the setpoint -> force curve through the autopilot's output stage and the motors fitted to the hover point
    # (thrustmap.py); the bundled twin and RotorPy take a thrust linear in force (the line through hover)
    force = None
    if resp.kind in ("px4", "ardupilot") and cfg.inner_model != "off":
        # the airframe's thrust-to-weight where the reported hover point allows it, else the autopilot's own motor
        # model (a vehicle that is not the airframe: vehiclefit.py)
        tc = vehiclefit.thrust_curve(resp.kind, values, hover_u, f.airframe.weight_N, f.airframe.thrust_max_N)
        force, f.motor_factor, f.thrust_source = tc.force, tc.motor_factor, tc.source
    f.tmap = inner.ThrustMap(hover_u, f.airframe.weight_N, 0.0, force=force)
    if f.thrust_source is not None:
        f.say(f"thrust curve: {f.tmap.force(0.0):.2f}..{f.tmap.force(1.0):.2f} N over setpoint 0..1 ({f.thrust_source}"
              f"{': the reported hover point does not fit the airframe' if f.thrust_source != 'airframe' else ''})")
    if cfg.hover_estimate:
        f.hover_est = inner.HoverEstimator(f.tmap, f.airframe.mass_kg, f.airframe.gravity_m_s2)
    kw = values.get("RPY_K_W")
    if cfg.output == "rates" and resp.kind == "rotorpy" and kw is not None and float(kw) > 0.0:
        # RotorPy's rate loop is M = I k_w (w_cmd - w): a torque interface; send the rates that give the attitude
        # SMC's angular acceleration, so the outer loop flies as offline (no inner-loop lag to model)
        c = f.coeffs
        f.rate_inv = ratecmd.RateLoopInversion(float(kw), (c.b1, c.b2, c.b3))
    ad = inner.adapt_outer_loop(f.ctl, f.gains, resp, cfg.output,
                                model=cfg.inner_model != "off" and f.rate_inv is None, z_lag="step")
    f.k_att, f.k_yaw = ad.k_att_1_s, ad.k_yaw_1_s
    if cfg.xy_predictor > 0.0 and ad.reference_lag_s > 0.0:
        ad = lagpredict.install(f.ctl, f.gains, ad, cfg.xy_predictor)
        f.xy_pred = f.ctl.shape_xy.predictor
    if cfg.inner_model != "off" and (resp.kind in ("px4", "ardupilot") or
                                     (resp.kind == "rotorpy" and f.rate_inv is None)):
        # the autopilot's own mixer arbitrates attitude against thrust (ArduPilot ATC_THR_MIX_*, PX4's
        # desaturation): quadlink's attitude-priority ceiling reads its s2/s4 -- here the inner loop's lag behind
        # the filtered command, not a torque shortage -- and capped U1 at 0.76-0.96 of the top in the climbs
        # (docs/history/flying-real-vehicles-sessions.md 11.6). RotorPy's controllers have no such arbitration (its rotor speeds are
        # clipped), and when quadlink's attitude SMC flies it (rates output through ratecmd.py) s2/s4 are that loop's
        # own: the ceiling stays there (off, its rates (2,0,-2)@90 step went 1.29 -> 1.69 x). Behind RotorPy's own
        # attitude PD (attitude output) s2/s4 are again the PD's lag, and on the ground its attitude is no tracking
        # at all: RotorPy's crazyfliebrushless (PD kp 3264) sat 2.3-4.6 s on the ground at the ceiling's floor (half
        # the airframe's top, its weight on a vehicle of thrust-to-weight 3.6; attitude (3,-2,-4) 3.1 / 3.1 / 4.2 x
        # offline); without the ceiling 1.27 / 1.25 / 1.47 x
        f.ctl.gains = f.ctl.gains.replace(  # after adapt_outer_loop (it replaces the gains)
            ceiling_attitude_gain_s_rad=0.0)
    f.xy_gain_scale, f.reference_lag_s, f.reaction_lag_s = ad.xy_gain_scale, ad.reference_lag_s, ad.reaction_lag_s
    # the z loop's boundary-layer slope within what the motors' lag allows (vehiclefit.z_switch_for_lag), behind the
    # vehicle's own attitude loop; not when quadlink's attitude SMC flies the rotors through a known rate loop
    # (ratecmd.py): measured on RotorPy's crazyflie (72 ms motors), its rates output did not ring (z 1.16-1.40 x
    # offline, 6-9 flips/s) and the bound made it slower (-9.7,-9.7,-2.6@18 z 1.33 -> 1.69 x) and overshoot y
    # 5.4 % on (6.3,-4.3,-9.3)@-82; the attitude output rang (z 3.32 x on (5.6,-8.9,-2.3)@-96) and is 8 of 8 with it
    f.thrust_lag = vehiclefit.thrust_lag_s(values, f.airframe)
    ksw = vehiclefit.z_switch_for_lag(f.ctl.gains, f.thrust_lag[0]) \
        if hasattr(f.ctl.gains, "k_switch_z_m_s2") and f.rate_inv is None else None
    if ksw is not None:
        f.z_switch_from = f.ctl.gains.k_switch_z_m_s2
        f.ctl.gains = f.ctl.gains.replace(k_switch_z_m_s2=ksw)
        f.say(f"z loop: k_switch_z {f.z_switch_from:.2f} -> {ksw:.2f} m/s^2 for a {f.thrust_lag[0] * 1e3:.0f} ms motor "
              f"lag ({f.thrust_lag[1]})")
    if hasattr(f.ctl, "filt_psi"):           # the heading turns as the autopilot and the rotors can (yaw.py)
        # the vehicle's thrust-to-weight: the thrust curve's top (vehiclefit.py, or the line through the reported
        # hover point) over the weight, in the controller's force units; the yaw authority scales with it (yaw.py)
        # when the vehicle is not the airframe (yaw.vehicle_thrust_to_weight; a curve fitted with the airframe's
        # thrust-to-weight, vehiclefit's "airframe" source, is the airframe's by construction)
        tw = yaw.vehicle_thrust_to_weight(f.airframe, f.tmap.force(1.0)) \
            if f.tmap is not None and f.thrust_source != "airframe" else None
        rate, acc, _ = yaw.limits(f.airframe, values, thrust_to_weight=tw)
        lead = resp.tau_yaw_s if cfg.output == "attitude" else 0.0     # the autopilot's own heading lag
        f.ctl.filt_psi = yaw.YawShaper(rate, acc, f.ctl.dt, lead_s=min(lead, 1.0))
        if cfg.output == "rates" and f.rate_inv is None and cfg.inner_model != "off" and \
                resp.kind in yaw.INTEGRATING_RATE_MODELS:     # its yaw target integrates the rates sent (yaw.py)
            f.ctl.filt_psi.target = yaw.target_for(values)
        f.yaw_limits = (rate, acc)
    f.say(f"inner loop: {resp.kind}, attitude response {resp.tau_att_s * 1e3:.0f} ms, rate {resp.tau_rate_s * 1e3:.0f}"
          f" ms (parameters: {', '.join(k for k, s in resp.sources.items() if s == 'vehicle') or 'none, defaults'});"
          f" x/y reference lag {f.reference_lag_s * 1e3:.0f} ms, x/y gains x{f.xy_gain_scale:.2f}"
          + (" (x/y feedback on the state predicted over the lag)" if f.xy_pred is not None else "")
          + (f"; rates P gain {f.k_att:.2f}/s" if cfg.output == "rates" and f.rate_inv is None else "")
          + (f"; rates sent as w + a/k_w through its rate P k_w {f.rate_inv.k_w:g}/s" if f.rate_inv else "")
          + (f"; heading turns at <= {math.degrees(f.yaw_limits[0]):.0f} deg/s, {math.degrees(f.yaw_limits[1]):.0f}"
             " deg/s^2" if f.yaw_limits else ""))


def observe_delay(f) -> None:
    """fly --estimator-latency-ms auto (loop._on_sample, every complete sample): the raw sample to the delay estimator
    while the vehicle flies our setpoints in the air (on the ground its rates do not answer them); reports the
    estimate when it first settles and whenever it moves by DELAY_SAY_S since it was last reported."""
    de = f.delay_est
    if de is None or not f.in_control or f.phase not in ("step", "hold") or f.start_xyz is None:
        return
    tel = f.tel
    st = tel.state
    ls = tel.landed_state
    if not (ls == mavlink.MAV_LANDED_STATE_IN_AIR if ls is not None else st[Z] - f.start_xyz[2] > DELAY_ABOVE_START_M):
        return
    de.observe(tel.t_s, st)
    said = f._delay_said
    if de.n_accepted and (said is None or abs(de.estimate_s - said) >= DELAY_SAY_S):
        f._delay_said = de.estimate_s
        f.say(f"estimator latency: {de.estimate_s * 1e3:.0f} ms (identified in flight, sharpness {de.contrast:.2f})")


def choose_clock(f) -> None:
    cfg, v = f.cfg, f.vehicle
    mode = cfg.clock
    # a lockstep vehicle's time moves only with our answers (flight.py keeps answering it while it lands)
    f.lockstep = mode == "frames"
    counts: list = []                          # (n_samples, t_sample) seen by the clock probe (sample_interval_s)
    if mode == "auto":
        mode = "wall"
        if v.bundled_sim and not cfg.resume:
            # the bundled simulator: lockstep (its clock waits for us: no new sample before our first setpoint)
            # or a free-running speed-up (its frames are its control periods, faster than we could tick on a
            # busy machine: answer each frame, as in lockstep) -> frames; real time -> wall, like a real vehicle
            mode, f.lockstep, counts = clockprobe.probe_bundled(f)
    f.wall_clocked = mode == "wall"
    if f.wall_clocked:
        f.deterministic = False
        if not cfg.resume:                     # a resumed flight is in the air: no probe before it steers
            z_switch_for_link(f, sample_interval_s(counts) or probe_interval_s(f))
        if cfg.rt_priority > 0:
            # a companion computer's control loop: SCHED_FIFO (the loop sleeps to just before each deadline,
            # so it takes ~20 % of a core at 250 Hz and cannot starve the machine)
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.rt_priority))
                f.say(f"real-time priority: SCHED_FIFO {cfg.rt_priority}")
            except (AttributeError, OSError) as e:
                f.say(f"warning: --rt-priority {cfg.rt_priority}: {e} (running at normal priority)")
        f.backlog_s = max(0.05, 3.0 / max(cfg.telemetry_hz or cfg.rate_hz, 1.0))
    f.say(f"control clock: {mode} ({'one tick per lockstep frame' if mode == 'frames' else f'{cfg.rate_hz:g} Hz on the vehicle time base, latency-compensated'})")


def sample_interval_s(counts) -> float | None:
    """The telemetry's mean sample interval [s] in vehicle time from (tel.n_samples, tel.t_s) observations: the
    vehicle-time span between the first and the last over the number of samples taken in it. Every sample is counted
    (the loop takes each one of a read: loop._iterate), so the figure is the link's, whatever the host's load does to
    how reads batch -- one observation per read sees only a read's newest sample, and the intervals between those
    (a1501e3's median) grew with the load. A lost sample lengthens the interval, as it lengthens the time between
    corrections. The span starts at the second observation: the first can be a sample sent before the vehicle took
    the stream's new rate (the bundled vehicle's first stamp at 50 Hz is 24 ms, then 40, 60, ...). None with fewer
    than MIN_INTERVAL_SAMPLES samples in the span or a clock that did not move on."""
    if len(counts) < 3:
        return None
    (n0, t0), (n1, t1) = counts[1], counts[-1]
    return span_interval_s(n0, t0, n1, t1)


def span_interval_s(n0: int, t0_s: float, n1: int, t1_s: float) -> float | None:
    """The mean sample interval [s] between two (tel.n_samples, tel.t_s) observations; None with fewer than
    MIN_INTERVAL_SAMPLES samples between them or a clock that did not move on."""
    if n1 - n0 < MIN_INTERVAL_SAMPLES or not t1_s > t0_s:
        return None
    return (t1_s - t0_s) / (n1 - n0)


def probe_interval_s(f, window_s: float = LOCKSTEP_PROBE_S) -> float | None:
    """sample_interval_s over window_s of the link (and at least MIN_INTERVAL_SAMPLES samples, within window_s + 1 s)."""
    tel, counts = f.tel, []
    t_end = f.clock() + window_s

    def done():
        if tel.n_samples > 0 and (not counts or counts[-1][0] != tel.n_samples):
            counts.append((tel.n_samples, tel.t_s))
        return f.clock() >= t_end and sample_interval_s(counts) is not None
    try:
        f._spin(done, window_s + 1.0, "measure the telemetry interval")
    except Exception:                          # noqa: BLE001 - no measurement: the motors' bound stays
        pass
    return sample_interval_s(counts)


def z_switch_for_link(f, ts: float | None) -> None:
    """Wall clock (a real link): the z loop's boundary-layer slope within what the motors' lag *plus the link's
    sampling and round trip* allows (vehiclefit.z_switch_for_lag with tau = motor lag + the sample interval beyond one
    control period + RTT_LAG_FRACTION x the round trip beyond two control periods). Between two samples, and over the round trip, the loop steers
    on predictions (predict.py); a new sample corrects the z sliding variable all at once, and the boundary layer's
    slope turns that into a thrust step. Measured on the slow link (PX4 rates (3, -2, -4), 50 Hz telemetry + 20 ms each
    way, real time, load 6): with robust_inner's slope 92 /s the hold's thrust setpoint limit-cycled at 12.5 Hz between
    0.34 and 0.59 (high-pass > 10 Hz RMS 0.101, lockstep 0.0023); slope 50 /s: 0.0073, 35: 0.0070, 22: 0.0052,
    settling unchanged (1.39-1.40 x offline). The round trip is bridged by the same predictions: with 20 / 40 ms each
    way the thrust's high-pass RMS was 0.009-0.072, counting it 0.003-0.018 (docs/offboard-loop.md 10.3). The round
    trip is the link guard's median TIMESYNC (None before its third reply). A lockstep vehicle is not measured."""
    if f.cfg.output == "actuator" or f.rate_inv is not None or not hasattr(f.ctl.gains, "k_switch_z_m_s2"):
        return
    f.link_sample_interval_s = ts
    if ts is None:
        return
    guard = getattr(f, "guard", None)
    rtt = guard.rtt_s if guard is not None else None
    f.link_rtt_s = rtt
    dt = 1.0 / f.cfg.rate_hz
    # a round trip within two control periods is what the lockstep loop the gains were chosen in has already
    # (one tick each way): only the part beyond it counts, so a loopback link (1-3 ms) keeps the lockstep slope
    extra = ts - dt + RTT_LAG_FRACTION * min(max((rtt or 0.0) - 2.0 * dt, 0.0), RTT_COUNTED_MAX_S)
    if extra <= 1e-4:
        return
    ksw = vehiclefit.z_switch_for_lag(f.ctl.gains, f.thrust_lag[0] + extra)
    if ksw is None:
        return
    if f.z_switch_from is None:
        f.z_switch_from = f.ctl.gains.k_switch_z_m_s2
    f.ctl.gains = f.ctl.gains.replace(k_switch_z_m_s2=ksw)
    rt = "" if rtt is None else f", a {rtt * 1e3:.0f} ms round trip"
    f.say(f"z loop: k_switch_z {f.z_switch_from:.2f} -> {ksw:.2f} m/s^2 for telemetry every {ts * 1e3:.1f} ms{rt} "
          f"(+ a {f.thrust_lag[0] * 1e3:.0f} ms motor lag)")


def z_switch_after_stream(f, n0: int, t0_s: float) -> None:
    """A resumed flight (--resume) has no clock probe before it steers: the z slope bound (z_switch_for_link) from the
    samples of its stream phase instead, (n0, t0_s) = (tel.n_samples, tel.t_s) at the stream's start."""
    ts = span_interval_s(n0, t0_s, f.tel.n_samples, f.tel.t_s)
    if f.wall_clocked and ts is not None:
        z_switch_for_link(f, ts)


def flips_per_s(log, columns, t_step_s) -> dict:
    """Sign flips per second of each sliding variable over the step + hold (the chattering figure)."""
    from quadlink.analysis.metrics import sign_flips_per_s
    import numpy as np
    if t_step_s is None or log.shape[0] < 2:
        return {}
    from quadlink.offboard.loop import PHASE_CODE
    ph = log[:, columns.index("phase")]
    keep = (log[:, 0] >= t_step_s - 1e-9) & np.isin(ph, [PHASE_CODE["step"], PHASE_CODE["hold"]])
    rows = log[keep]
    if rows.shape[0] < 2:
        return {}
    t = rows[:, columns.index("t_tick")] if "t_tick" in columns else rows[:, 0]
    return {name: sign_flips_per_s(t, rows[:, columns.index(name)]) for name in ("s2", "s4", "s6", "s8", "sx", "sy")}


def stats(f) -> dict:
    d = {"control_clock": "wall" if f.wall_clocked else "frames", "stalls": f.n_stalls,
         "max_stall_s": f.max_stall_s, "backlog_skips": f.n_backlog_skips,
         "vehicle_time_ratio": f.vclock.ratio, "watchdog_worst_ratio": f.watchdog.worst_ratio,
         "inner_response": f.response.as_dict(), "reference_lag_s": f.reference_lag_s, "xy_gain_scale": f.xy_gain_scale,
         "reaction_lag_s": f.reaction_lag_s,
         "autopilot_angle_boost": f.autopilot_boosts, "ground_restarts": f.liftoff.restarts,
         "yaw_limits": None if f.yaw_limits is None else {"rate_rad_s": f.yaw_limits[0], "accel_rad_s2": f.yaw_limits[1]},
         "thrust_lag_s": f.thrust_lag[0], "thrust_lag_source": f.thrust_lag[1],
         "z_switch_m_s2": None if f.z_switch_from is None else [f.z_switch_from, f.ctl.gains.k_switch_z_m_s2],
         "link_sample_interval_s": f.link_sample_interval_s, "link_rtt_counted_s": f.link_rtt_s}
    if f.wall_clocked:
        d.update(f.sched.as_dict(f.cfg.rate_hz))
    if f.rate_inv is not None:
        d.update(f.rate_inv.as_dict())
    if f.tmap is not None:
        d["thrust_hover_setpoint"] = f.tmap.hover_u
        d["thrust_scale_estimate"] = f.tmap.scale
        d["thrust_force_range_N"] = [f.tmap.force_min_N, f.tmap.force(1.0)]
        d["thrust_motor_factor"] = f.motor_factor
        d["thrust_curve_source"] = f.thrust_source
    if f.xy_pred is not None:
        d["xy_predictor_s"] = f.xy_pred.horizon_s
    d["estimator_latency"] = f.delay_est.as_dict() if f.delay_est is not None else \
        {"mode": "told", "estimate_s": f.predictor.sample_delay_s}
    if math.isfinite(f.predictor.last_horizon_s):
        d["last_horizon_s"] = f.predictor.last_horizon_s
    return d
