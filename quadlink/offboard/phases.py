"""The flight's set-up phases, before it moves the vehicle: connect (wait_heartbeat -> detect -> configure ->
wait_telemetry), preflight (every target checked), start (stream -> arm -> offboard). A mixin of Flight
(flight.py), which keeps the state machine's commands, abort and landing; the legs are legs.py.
"""
from __future__ import annotations

import logging
import math

from quadlink import outputs
from quadlink.link import mavlink
from quadlink.core.model import PSI, X, Y, Z
from quadlink.offboard import compensate, detect
from quadlink.offboard.commands import CommandClient
from quadlink.offboard.linkguard import LinkGuard
from quadlink.offboard.loop import restart
from quadlink.offboard.offboard import SetpointEncoder
from quadlink.offboard.params import ParamClient
from quadlink.offboard.safety import FlightAbort, prearm_refusal
from quadlink.sim.monitor import EXIT_ABORTED, EXIT_REFUSED


# said once when no autopilot answers (docs/flying-real-vehicles.md, "Ports")
NO_VEHICLE_HINT = ("; PX4 sends to udp 14540 (offboard API) and 14550 (ground station): listen with "
                   "--connect udpin:0.0.0.0:14540 (ArduPilot SITL: tcp:127.0.0.1:5760 or udpin:0.0.0.0:14550); "
                   "check that the vehicle is running and sends to this machine")

_log = logging.getLogger("quadlink.offboard")


class SetupMixin:
    """connect_phase, preflight, start and what they need (parameters, thrust scaling, telemetry rates)."""
    in_control: bool                  # set here by start(), read by EventLoop's in-control checks
    streaming: bool

    def connect_phase(self) -> None:
        """wait_heartbeat -> detect -> configure -> wait_telemetry: ends with start_xyz, the origin of every
        relative target (no command that moves the vehicle has been sent)."""
        cfg, tel = self.cfg, self.tel
        what = (f"{len(cfg.waypoints)} waypoints" if cfg.waypoints else cfg.trajectory_label if cfg.trajectory
                else f"target {tuple(cfg.target)} (paper frame, relative to start)")
        self.say(f"connecting {cfg.connect}; output {cfg.output}, {what}, rate {cfg.rate_hz:g} Hz")
        # 1. heartbeat from an autopilot (component 1)
        try:
            self._spin(lambda: tel.heartbeat is not None, cfg.heartbeat_timeout_s,
                       f"wait for an autopilot HEARTBEAT on {cfg.connect}")
        except FlightAbort as e:
            st = self.conn.stats
            extra = ""
            if st.rx_sig_rejected:
                extra = (f"; {st.rx_sig_rejected} packets were dropped for a missing or wrong signature "
                         f"(check --signing-key)")
            elif st.rx_bad:
                extra = f"; {st.rx_bad} undecodable packets"
            else:
                extra = NO_VEHICLE_HINT
            raise FlightAbort(f"{e}{extra}", code=EXIT_ABORTED, land=False) from None
        hb = tel.heartbeat
        self.goto("detect", f"HEARTBEAT from system {tel.target_system} component 1 (autopilot={hb.autopilot})")
        try:
            v = detect.from_heartbeat(hb.autopilot, tel.target_system, 1, hb.type, cfg.autopilot)
        except ValueError as e:
            raise FlightAbort(str(e), code=EXIT_REFUSED, land=False) from None
        self.vehicle = v
        self.cmds = CommandClient(self.conn, v.system, v.component)
        self.params = ParamClient(self.conn, v.system, v.component, bytewise=v.profile.param_bytewise)
        self.guard = LinkGuard(self.conn, v.system, v.component, max_rtt_s=cfg.max_rtt_s or float("inf"),
                               say=self.say)
        # 2. what is it: AUTOPILOT_VERSION (version, capabilities)
        c = self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                         what="request AUTOPILOT_VERSION", timeout_s=3.0, fatal=False)
        if c.accepted:
            try:
                self._spin(lambda: tel.version is not None, 2.0, "wait for AUTOPILOT_VERSION")
            except FlightAbort:
                pass
        if tel.version is not None:
            v.identify(tel.version)
            tel.rotor_speeds = v.bundled_sim
            self.deterministic = v.bundled_sim
            if v.bundled_sim:
                # its frame always ends with LOCAL_POSITION_NED (docs/sim_vehicle.md): wait for it even on a
                # busy machine rather than answer with last frame's position (a lost one still times out)
                tel.pair_wait_s = 0.05
        self.say(f"vehicle: {v.label}; mode {v.mode_name(hb.custom_mode)}, "
                 f"{'armed' if hb.armed else 'disarmed'}")
        refusal = outputs.get(cfg.output).refusal(v)
        if refusal:
            raise FlightAbort(refusal, code=EXIT_REFUSED, land=False)
        # 3. configure: parameters, thrust scaling, telemetry rates
        self.goto("configure")
        for name, value in cfg.set_params:
            self._set_param(name, value)
        t_max = self._thrust_scaling()
        self.encoder = SetpointEncoder(cfg.output, self.conn.mav, v.system, v.component, self.airframe, t_max)
        compensate.configure(self, t_max)
        self.freeze = make_freeze_governor(self)
        self._request_telemetry()
        # 4. fresh attitude + local position
        self.goto("wait_telemetry")
        self._spin(lambda: tel.n_samples > 0 and tel.landed_state is not None or tel.n_samples > 50, 10.0,
                   "wait for ATTITUDE + LOCAL_POSITION_NED telemetry")
        # staleness counts from now at the earliest: a lockstep vehicle that has not been answered yet only
        # re-sends its frame once a second, so the frame we hold may already be older than the limit
        self._stale_from = self.clock()
        self.check_stale = True
        self.say(f"telemetry: {'paired' if tel.paired else 'unpaired'} attitude/position, "
                 f"landed_state {tel.landed_name}")
        compensate.choose_clock(self)
        st = tel.state
        self.start_xyz = (st[X], st[Y], st[Z])

    def preflight(self, targets_abs) -> None:
        """Geofence every absolute paper-frame target (and path point); never arm in the air or in an unexpected
        mode. A vehicle left in LAND/RTL on the ground (e.g. by our last flight) is first switched to the
        profile's hold mode, as MAVSDK's action plugin does before arming."""
        cfg, tel, v = self.cfg, self.tel, self.vehicle
        self.goto("preflight")
        if targets_abs:
            self.target_abs = tuple(targets_abs[0])
        for tgt in targets_abs:
            why = cfg.fence.check(self.start_xyz, tgt)
            if why:
                raise FlightAbort(f"refused before arming: {why}", code=EXIT_REFUSED, land=False)
        if cfg.resume:
            # --resume (docs/reliability.md): a restarted controller takes over a vehicle in flight. Never
            # arms; streams from the current state (the SMC restarts there: no step in commanded thrust), then
            # asks for the offboard mode unless the vehicle is still in it; the target is relative to here.
            if not tel.armed or tel.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND:
                raise FlightAbort("--resume: the vehicle is not flying (armed, in the air); fly without --resume",
                                  code=EXIT_REFUSED, land=False)
            self.say(f"resume: taking over in {v.mode_name(tel.heartbeat.custom_mode)} at "
                     f"{tuple(round(a, 3) for a in self.start_xyz)} (paper frame)")  # type: ignore[attr-defined]
            return
        hb = tel.heartbeat
        prof = v.profile
        if not hb.armed and not v.armable_mode(hb.custom_mode) and \
                tel.landed_state in (mavlink.MAV_LANDED_STATE_ON_GROUND, None) and \
                prof.mode_key(hb.custom_mode) in (prof.mode_key(prof.land_mode()), *self._rtl_keys()):
            hold = v.profile.hold_mode()
            self.say(f"the vehicle is on the ground in {v.mode_name(hb.custom_mode)}: switching to "
                     f"{v.mode_name(hold)} before arming")
            self._mode_cmd_seq = tel.n_heartbeats
            self.set_mode(hold, what=f"set mode {v.mode_name(hold)}")
            self._wait_heartbeat_mode(hold, 3.0, f"wait for {v.mode_name(hold)} in HEARTBEAT")
        why = prearm_refusal(v, tel.heartbeat, tel.landed_state)
        if why:
            raise FlightAbort(f"refused before arming: {why}", code=EXIT_REFUSED, land=False)

    def _rtl_keys(self) -> tuple:
        v = self.vehicle
        try:
            return (v.profile.mode_key(v.profile.custom_mode("RTL")),)
        except (KeyError, ValueError, NotImplementedError, AttributeError):
            return ()

    def start(self) -> None:
        """stream (>= 1 s of vehicle time, hold at the start) -> arm -> offboard: ends in control."""
        cfg, tel, v = self.cfg, self.tel, self.vehicle
        st = tel.state
        restart(self.ctl, st, self.start_xyz, st[PSI])     # hold at the start, heading kept
        self.streaming = True
        self.goto("stream", "setpoints streaming (hold at start) before any mode change")
        self._on_sample()          # answer the sample we already have (a lockstep vehicle waits for it)
        t_s0, n0 = tel.t_s, tel.n_samples
        self._spin(lambda: tel.t_s - t_s0 >= 1.0, 30.0, "stream setpoints for 1 s")
        if cfg.resume:             # no clock probe before a resumed flight steers: its stream is the probe
            compensate.z_switch_after_stream(self, n0, t_s0)
        # 7. arm, then the offboard mode
        if not cfg.resume:
            self.goto("arm")
            self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm",
                         achieved=self._heartbeat_shows(lambda hb: hb.armed))
            self._spin(lambda: tel.armed, 3.0, "wait for the armed HEARTBEAT")
        mode = v.offboard_mode(cfg.gps)
        self.goto("offboard", f"request {v.mode_name(mode)}")
        self._mode_cmd_seq = tel.n_heartbeats     # only heartbeats handled after the request count
        if not (cfg.resume and v.in_mode(tel.heartbeat.custom_mode, mode)):
            self.set_mode(mode, what=f"set mode {v.mode_name(mode)}")
            self._wait_heartbeat_mode(mode, 3.0, "wait for the offboard mode in HEARTBEAT")
        self.offboard = mode
        self.in_control = True             # from now on leaving the mode or disarming ends the flight

    def _set_param(self, name: str, value: float) -> None:
        """PARAM_SET, confirmed by the echoed PARAM_VALUE (reference §4.2: no COMMAND_ACK for parameters); the
        type is the one the vehicle reported, and integers go in the profile's encoding (PX4 bytewise,
        ArduPilot a C cast)."""
        p = self.params
        r = p.read(name, self.clock())
        self._spin(lambda: r.done, 3.0, f"read parameter {name}")
        if r.timed_out:
            raise FlightAbort(f"--param {name}: the vehicle has no such parameter (no PARAM_VALUE)", code=EXIT_REFUSED,
                              land=False)
        ptype = r.param_type
        wire = float(value)
        if ptype in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32, mavlink.MAV_PARAM_TYPE_INT16,
                     mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT8):
            if value != int(value):
                raise FlightAbort(f"--param {name}={value:g}: {name} is an integer parameter", code=EXIT_REFUSED, land=False)
            wire = self.vehicle.profile.encode_int(int(value))
        for _ in range(3):
            p.values.pop(name, None)
            self.conn.send(self.conn.mav.param_set_encode(self.vehicle.system, self.vehicle.component,
                                                          name.encode("ascii"), wire, ptype))
            try:
                self._spin(lambda: name in p.values, 1.0, f"PARAM_SET {name}")
                break
            except FlightAbort:
                continue
        got = p.values.get(name)
        if got is None or abs(float(got) - float(value)) > 1e-6 * max(1.0, abs(float(value))):
            raise FlightAbort(f"--param {name}={value:g}: the vehicle kept {got!r}", code=EXIT_REFUSED, land=False)
        self.say(f"parameter {name} = {got}")

    def _thrust_scaling(self) -> float:
        """T_max [N] such that thrust = U1 / T_max; see offboard.py and docs/flying-real-vehicles.md."""
        cfg, v = self.cfg, self.vehicle
        if not outputs.get(cfg.output).hover_scaled:
            if cfg.hover_throttle is None:
                return self.airframe.thrust_max_N           # the airframe's own curve: 4 b w_max^2
            # the actuator output's throttle channel is the same normalized collective (PX4 <= 1.13 actuator
            # controls); a hover throttle the user gives scales it as it scales the attitude/rates thrust
            t_max = self.airframe.weight_N / cfg.hover_throttle
            self.say(f"thrust scaling: --hover-throttle = {cfg.hover_throttle:.4f} -> throttle = U1 / {t_max:.3f} N "
                     f"(the airframe's own curve: U1 / {self.airframe.thrust_max_N:.3f} N)")
            return t_max
        why = v.profile.thrust_refusal(self.read_param)
        if why:
            raise FlightAbort(why, code=EXIT_REFUSED, land=False)
        name = v.profile.hover_thrust_param
        if cfg.hover_throttle is not None:
            hover, src = cfg.hover_throttle, "--hover-throttle"
        else:
            hover, src = self.read_param(name), name
            if hover is None:
                raise FlightAbort(f"cannot read {name}: give the hover throttle with --hover-throttle",
                                  code=EXIT_REFUSED, land=False)
        if not (0.05 <= float(hover) <= 0.95):
            raise FlightAbort(f"hover throttle {src} = {hover!r} is outside 0.05..0.95", code=EXIT_REFUSED, land=False)
        t_max = self.airframe.weight_N / float(hover)
        self.say(f"thrust scaling: {src} = {float(hover):.4f} -> thrust = U1 / {t_max:.3f} N "
                 f"({v.profile.label}: {v.profile.thrust_meaning})")
        return t_max

    def _request_telemetry(self) -> None:
        interval_us = 1e6 / (self.cfg.telemetry_hz or self.cfg.rate_hz)
        for mid, us in ((mavlink.MAVLINK_MSG_ID_ATTITUDE, interval_us),
                        (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us),
                        (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2e5)):
            c = self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, us, what=f"SET_MESSAGE_INTERVAL {mid}",
                             fatal=False, timeout_s=3.0)
            if not c.accepted:
                self.say(f"warning: {c.describe()} (relying on the vehicle's default streams)")


FREEZE_HOLD_DEFAULT_S = 0.6     # attitude/rates: the freeze the setpoints are kept safe to hold (issue 14)


def make_freeze_governor(f):
    """The flight's FreezeGovernor (offboard/freeze.py), or None (actuator output, a controller without the
    SMC's shaped references, or freeze_hold_s = 0)."""
    from quadlink.offboard.freeze import FreezeGovernor
    cfg, ctl = f.cfg, f.ctl
    hold = cfg.freeze_hold_s
    if hold is None:
        hold = FREEZE_HOLD_DEFAULT_S if cfg.output in ("attitude", "rates") else 0.0
    if hold <= 0.0 or not (hasattr(ctl, "shape_z") and hasattr(ctl, "shape_xy")):
        return None
    g = f.gains
    # after a freeze the x/y braking reaches the vehicle through the inner loop's lag (FreezeGovernor.recover
    # puts the plan's braking in front of the reference's smoothing and delay; the rates output's tilt error decays
    # at 1 / k_att on top: inner.reaction_lag_s)
    lag_xy = f.reaction_lag_s + 5.0 * ctl.dt
    gov = FreezeGovernor(ctl, hold_s=hold, margin_m=cfg.freeze_margin_m, lag_xy_s=lag_xy,
                         tilt_max_rad=math.radians(g.tilt_max_deg), measured_stop=cfg.freeze_measured_stop,
                         speed_bound=cfg.freeze_speed_bound, climb_brake_cap=cfg.freeze_climb_brake_cap)
    gov.lift_force_held = f.rate_inv is None        # heldrates._toward_rate_bound: a held rate, not a held torque
    # a climb's approach a freeze can hold (offboard/climbhold.py); not through RotorPy's torque-law inversion (a held
    # torque: its rates turn (3, -2, -4) @ -135 lost its nominal y, 1.92 -> 2.69 x; docs/flying-real-vehicles.md s. 18)
    # the default (None): on (rates: real time, stall:0.6@0.7-0.8 of (3,-2,-4) and the 10 m diagonal: paths <= 1.02 ->
    # <= 0.28 m; attitude: lockstep vfreeze 0.6 @ 0.75 / 0.9 of the listed four 0.70 / 0.61 -> 0.36 / 0.39 m)
    on = cfg.freeze_climb_profile if cfg.freeze_climb_profile is not None else cfg.output in ("rates", "attitude")
    if on and gov.lift_force_held:
        from quadlink.offboard.climbhold import install
        prof = install(gov, ctl)
        if cfg.output == "attitude":
            # the climb brake cap's floor: a(v) only in a fast climb on a trusted thrust map, b elsewhere (climbtrust.py;
            # a(v) everywhere: a 20 % high hover throttle, PX4 (3,-2,-4), x/y 2.01 x offline; a 30 ms late estimate,
            # x/y circling the target); b on RotorPy (a(v) there: its 10 m z 1.18 -> 1.44 x, the turn's y 1.66 -> 1.78)
            from quadlink.offboard.climbtrust import MAP_TRUST, SLOW_M_S, MapTrustedBraking
            rotorpy = f.response.kind == "rotorpy"        # compensate.configure set f.response and f.tmap
            gov.climb_profile = None if rotorpy else MapTrustedBraking(prof, f.tmap)
        f.say(f"climb profile: braking {prof.a0:.2f} m/s^2 at rest, {prof.brake_m_s2(2.0):.2f} at 2 m/s, at most "
              f"{prof.b:.2f}" + (f"; coast bound (b {prof.b:.2f} m/s^2)" if prof.coast else "")
              + ("" if cfg.output != "attitude" else "; the brake cap keeps b" if gov.climb_profile is None else
                 f"; the brake cap counts it from {SLOW_M_S[1]:g} m/s (b below {SLOW_M_S[0]:g}) while the "
                 f"thrust-scale estimate is <= {1.0 + MAP_TRUST:g}"))
    f.say(f"freeze guard: setpoints safe to hold for {hold:g} s (stop within {cfg.freeze_margin_m:g} m of the "
          f"target), x/y reaction {lag_xy * 1e3:.0f} ms" + ("; rates bounded to stay under "
          f"{math.degrees(gov.tilt_safe):.0f} deg" if cfg.output == "rates" else ""))
    return gov
