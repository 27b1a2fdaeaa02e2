"""The flight: a state machine with one log line per transition, over one event loop.

    wait_heartbeat -> detect -> configure (params, telemetry rates) -> wait_telemetry -> preflight
    -> stream (>= 1 s of vehicle time before any mode request, reference §1.2) -> arm -> offboard
    (PX4 OFFBOARD / ArduPilot GUIDED or GUIDED_NOGPS) -> step (fly to the target) -> hold -> land
    -> wait_landed -> disarm -> done

Event loop (`_spin`, in loop.py): poll the link (raw datagrams + parse_buffer in quadlink.link), feed telemetry,
COMMAND_ACK and PARAM_VALUE handlers, and on every new telemetry sample run the controller and send exactly
one setpoint (so a lockstep vehicle that waits for a setpoint per step always gets one). Commands never block
the stream: they are retried from the loop (commands.py). Safety checks run every iteration.

Time: phases are timed on the vehicle clock (telemetry time_boot_ms), network timeouts (ACK, staleness) on
our monotonic clock. So lockstep flights take the same vehicle time as real-time ones.
"""
from __future__ import annotations

import array
import logging
import math
import time

from quadlink import outputs
from quadlink.control import make_controller
from quadlink.link import LinkError, MavConnection, SigningState, mavlink
from quadlink.link.endpoint import LinkUnreachable
from quadlink.core.model import PSI, X, Y, Z, coefficients
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard import compensate, detect
from quadlink.offboard.commands import CommandClient
from quadlink.offboard.config import FlightResult, FlyConfig  # noqa: F401  (re-exported)
from quadlink.offboard.legs import LegsMixin
from quadlink.offboard.linkguard import LinkGuard
from quadlink.offboard.loop import LOG_COLUMNS, NCOL, PHASE_CODE, PHASES, PREARM_PHASES, EventLoop, restart  # noqa: F401  (LOG_COLUMNS, PHASE_CODE re-exported)
from quadlink.offboard.offboard import SetpointEncoder
from quadlink.offboard.params import ParamClient
from quadlink.offboard.sources import SourceWatch
from quadlink.offboard.safety import FlightAbort, Interrupt, prearm_refusal
from quadlink.offboard.telemetry import UNREAD_STREAMS, Telemetry
from quadlink.sim.monitor import EXIT_ABORTED, EXIT_INTERRUPTED, EXIT_OK, EXIT_REFUSED


# said once when no autopilot answers (docs/flying-real-vehicles.md, "Ports")
NO_VEHICLE_HINT = ("; PX4 sends to udp 14540 (offboard API) and 14550 (ground station): listen with "
                   "--connect udpin:0.0.0.0:14540 (ArduPilot SITL: tcp:127.0.0.1:5760 or udpin:0.0.0.0:14550); "
                   "check that the vehicle is running and sends to this machine")


_log = logging.getLogger("quadlink.offboard")


class Flight(LegsMixin, EventLoop):
    """The state machine (phases, commands, landing) over EventLoop's tick (loop.py)."""

    def __init__(self, cfg: FlyConfig, conn: MavConnection | None = None, out=None):
        self.cfg = cfg
        self.out = out                     # an explicit stream (tests, benches); None: the quadlink.offboard logger
        self.airframe = cfg.airframe or load_airframe()
        self.gains = cfg.gains or load_gains()
        self.coeffs = coefficients(self.airframe)
        self.clock = time.monotonic
        self.conn = conn
        self._own_conn = conn is None
        self.tel = Telemetry(self.clock, on_text=self._on_text)
        self.vehicle: detect.Vehicle | None = None
        self.cmds: CommandClient | None = None
        self.params: ParamClient | None = None
        self.phase = "wait_heartbeat"
        self.transitions: list = []
        self.ctl = make_controller(cfg.controller, self.airframe, None if cfg.controller == "pid" else self.gains,
                                   cfg.rate_hz, output=outputs.get(cfg.output).stage)
        self.encoder: SetpointEncoder | None = None
        self.streaming = False
        self.stream_start_t = None
        self.step_t0 = None
        self.start_xyz = None
        self.target_abs = None
        self.arrived_t = None
        self._pending_step = None
        self._mode_cmd_seq = 0             # heartbeats counted when the mode was requested
        self.in_control = False            # armed + in our offboard mode, confirmed by HEARTBEAT
        self._next_heartbeat = 0.0
        self._stale_from = 0.0
        self._select_fd = None
        self._tlog_anchor = None
        self.deterministic = False         # set for the bundled sim_vehicle (see _spin)
        self._backlog = None
        self._backlog_now = 0.0
        self._hb_msg = None
        self.offboard = None
        self.next_tick_t = -1.0
        self.dt = 1.0 / cfg.rate_hz
        self.last_msg = None
        self.u = (self.airframe.weight_N, 0.0, 0.0, 0.0)
        self.omega = 0.0
        self.buf = array.array("d")
        self.n_ticks = 0
        self.n_setpoints = 0
        self.check_stale = False
        self.intr = None
        self.handler_errors = 0
        self.sources = SourceWatch()       # one system/component id from two addresses (sources.py)
        self.n_stale_frames = 0            # samples not answered because a newer frame was already here
        self.guard: LinkGuard | None = None
        self.tick_hook = None              # bench: called with (rx_wall, tx_wall) after each setpoint send
        self.legs: list = []               # per-leg metrics (fly_to / follow)
        self.waypoints = tuple(cfg.waypoints)   # quadlink.paths.Waypoint (or the vehicle's mission, _fly)
        self.first_step_t0 = None          # vehicle time the first leg started (the report's t = 0)
        self.yaw_ref = cfg.yaw_rad         # the current leg's heading (paper) [rad]; None = keep
        self.div_ref = None                # (leg start, target) the divergence check judges against
        self._traj = None                  # (trajectory, vehicle t0) while following
        self._traj_origin = (0.0, 0.0, 0.0)  # absolute paper-frame point the trajectory is relative to
        self._track_err = [0.0, 0, 0.0]
        self.lockstep = False              # the vehicle's time waits for our answers (compensate.choose_clock)
        compensate.init(self)              # control clock, predictor, inner-loop model (compensate.py)
        self.freeze = None                 # offboard/freeze.py FreezeGovernor (attitude/rates, after configure)

    # ------------------------------------------------------------------ logging
    def say(self, text: str) -> None:
        if self.cfg.quiet:
            return
        t = self.tel.t_s
        ts = f"t={t:8.3f}s" if t >= 0 else "t=   --   "
        if self.out is not None:
            print(f"[fly] {ts} {text}", file=self.out, flush=True)
        else:
            _log.log(logging.ERROR if text.startswith("ABORT") else logging.INFO, "[fly] %s %s", ts, text)

    def _on_text(self, severity, text):
        self.say(f"vehicle: {text}")

    def goto(self, phase: str, why: str = "") -> None:
        old = self.phase
        self.phase = phase
        self.transitions.append((self.tel.t_s, old, phase, why, self.clock()))
        self.say(f"{old} -> {phase}" + (f": {why}" if why else ""))

    # ------------------------------------------------------------------ commands
    def command(self, cmd: int, *params: float, what: str, timeout_s: float = 5.0, fatal: bool = True):
        n_text = len(self.tel.statustexts)
        c = self.cmds.send(cmd, *params, now=self.clock())
        self._spin(lambda: c.done, timeout_s, what)
        if not c.accepted and fatal:
            if not c.timed_out:          # give the vehicle's STATUSTEXT explaining a denial a moment to arrive
                t_end = self.clock() + 0.2
                self._spin(lambda: self.clock() >= t_end, 1.0, what)
            texts = [t for _, t in self.tel.statustexts[n_text:]]
            why = f" (vehicle says: {'; '.join(texts)})" if texts else ""
            raise FlightAbort(f"{what} failed: {c.describe()}{why}")
        return c

    def set_mode(self, mode: int, what: str, fatal: bool = True):
        """MAV_CMD_DO_SET_MODE to `mode` (a HEARTBEAT custom_mode; the profile gives the params)."""
        v = self.vehicle
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.tel.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, base, *v.profile.set_mode_params(mode), what=what,
                            fatal=fatal)

    def read_param(self, name: str, timeout_s: float = 3.0):
        r = self.params.read(name, self.clock())
        self._spin(lambda: r.done, timeout_s, f"read parameter {name}")
        return None if r.timed_out else r.value

    def _wait_heartbeat_mode(self, mode: int, timeout_s: float, what: str) -> None:
        v = self.vehicle
        self._spin(lambda: self.tel.heartbeat is not None and v.in_mode(self.tel.heartbeat.custom_mode, mode)
                   and self.tel.heartbeat.seq > self._mode_cmd_seq, timeout_s, what)

    # ------------------------------------------------------------------ the flight
    def run(self) -> FlightResult:
        code, reason = EXIT_OK, "ok"
        try:
            self.open_link()
            with Interrupt() as self.intr:
                code, reason = self.guarded(self._fly)
                if code == EXIT_OK:
                    reason = "flight complete"
        except LinkUnreachable as e:          # nothing answers there: no vehicle (exit 1, as documented)
            code, reason = EXIT_ABORTED, f"{e}{NO_VEHICLE_HINT}"
        except LinkError as e:
            code, reason = EXIT_REFUSED, str(e)
        finally:
            if self._own_conn and self.conn is not None:
                self.conn.close()
        if code == 0:
            self.goto("done", reason)
        return self.result(code, reason)

    def open_link(self) -> None:
        """Open the MAVLink connection (unless one was given) and set up signing; LinkError if it cannot."""
        cfg = self.cfg
        if self.conn is None:
            self.conn = MavConnection(cfg.connect, cfg.source_system, cfg.source_component, tlog=cfg.log,
                                      tlog_clock_us=self.tlog_clock_us)
        self.conn.skip_decode = UNREAD_STREAMS    # counted and logged, not decoded (issue 12: parse what is read)
        # tcpin accepts several clients (fileno is the listening socket): let the link layer wait there
        self._select_fd = None if self.conn.endpoint.kind == "tcpin" else (self.conn.fileno(),)
        self._hb_msg = self.conn.mav.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                      mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      mavlink.MAV_STATE_ACTIVE)
        if cfg.signing_key is not None:
            # a packet whose signature does not verify is refused either way (quadlink.link.connection)
            self.conn.setup_signing(cfg.signing_key, cfg.signing_link_id, True,
                                    allow_unsigned=None if cfg.require_signing else (lambda _mid: True),
                                    state=SigningState(cfg.signing_key, cfg.signing_timestamp_file),
                                    unsigned_peers=not cfg.require_signing)
            self.say(f"signing: on (link id {cfg.signing_link_id}); unsigned input "
                     f"{'refused' if cfg.require_signing else 'accepted'}, badly signed input refused")

    def guarded(self, fn, *args):
        """Run a phase (or several); an abort is logged once, handled (_emergency) and returned as (code, reason)
        instead of raised. (EXIT_OK, "ok") when fn returns."""
        try:
            fn(*args)
            return EXIT_OK, "ok"
        except FlightAbort as e:
            if self.phase not in PREARM_PHASES or self.phase == "stream":
                self.say(f"ABORT: {e}")     # before streaming nothing is to be undone: the caller says it once
            self._emergency(e)
            return e.code, str(e)
        except KeyboardInterrupt:
            reason = "interrupted twice (Ctrl-C): left the vehicle to its failsafe"
            self.say(reason)
            return EXIT_INTERRUPTED, reason
        except Exception as e:          # noqa: BLE001 - a bug in a phase (the control tick, a handler) must not
            # leave the autopilot flying the last setpoint until its offboard timeout: abort as for a fault, land
            # if we had control, and say what broke (the traceback goes to the log at debug level)
            _log.debug("internal error in phase %s", self.phase, exc_info=True)
            abort = FlightAbort(f"internal error in phase {self.phase}: {type(e).__name__}: {e}", code=EXIT_ABORTED)
            self.say(f"ABORT: {abort}")
            self._emergency(abort)
            return abort.code, str(abort)

    def result(self, code: int, reason: str) -> FlightResult:
        """The FlightResult of what has been flown so far (log, link statistics, legs)."""
        import numpy as np
        log = np.frombuffer(self.buf, dtype=float).reshape(-1, NCOL).copy() if len(self.buf) else \
            np.zeros((0, NCOL))
        stats = dict(self.conn.stats.as_dict()) if self.conn is not None else {}
        stats.update(ticks=self.n_ticks, setpoints=self.n_setpoints, samples=self.tel.n_samples,
                     paired_telemetry=self.tel.paired, telemetry_rejected=self.tel.rejected,
                     telemetry_rejected_reasons=dict(self.tel.rejected_reasons), handler_errors=self.handler_errors,
                     stale_frames_skipped=self.n_stale_frames)
        if self.guard is not None:
            stats.update(self.guard.as_dict())
        stats.update(compensate.stats(self))
        if self.freeze is not None:
            stats.update(self.freeze.as_dict())
        return FlightResult(code, reason, self.vehicle, log, self.first_step_t0, self.start_xyz, self.target_abs,
                            self.transitions, stats, list(self.legs))

    def _emergency(self, e: FlightAbort) -> None:
        """After an abort: stop commanding; land (or hold) if we had taken control, then exit."""
        self.streaming = False
        self.check_stale = False
        self.in_control = False
        had_control = self.phase in ("offboard", "step", "hold", "arm")
        self.goto("abort")                 # the reason: the ABORT line above, or the caller's one line
        if self.vehicle is None or self.cmds is None or not had_control:
            return
        if not e.land and "stale" not in str(e):
            return
        # The vehicle may be gone; one best-effort request without waiting long.
        if e.code == EXIT_INTERRUPTED:
            try:
                self.streaming = True      # keep the stream alive while landing (lockstep + PX4 offboard)
                self._land_sequence()
                self.say("landed after Ctrl-C")
            except FlightAbort as e2:
                self.say(f"landing after Ctrl-C failed: {e2}")
            return
        try:
            self._request_land(fatal=False, timeout_s=1.0)
        except FlightAbort:
            pass

    def _fly(self) -> None:
        """The CLI's flight, in phases: connect, preflight (every target checked), start, the legs, land."""
        cfg = self.cfg
        self.connect_phase()
        if cfg.mission == "vehicle":
            self.waypoints = self.vehicle_mission()
        legs = self.plan_legs()
        self.preflight([leg[1] for leg in legs if leg[0] == "goto"] + self._path_extent(legs))
        self.start()
        for i, leg in enumerate(legs):
            if leg[0] == "goto":
                _, tgt, yaw, hold = leg
                self.fly_to(tgt, yaw, hold, label=f"leg {i + 1}/{len(legs)}" if len(legs) > 1 else "")
            else:
                self.follow(leg[1], label=leg[2])
        if not cfg.land:
            self.say(f"--no-land: leaving the vehicle in offboard at the target; the offboard-loss failsafe "
                     f"({self.vehicle.profile.offboard_loss_param}) takes over when we stop streaming")
            return
        self._land_sequence()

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
        t_s0 = tel.t_s
        self._spin(lambda: tel.t_s - t_s0 >= 1.0, 30.0, "stream setpoints for 1 s")
        # 7. arm, then the offboard mode
        if not cfg.resume:
            self.goto("arm")
            self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
            self._spin(lambda: tel.armed, 3.0, "wait for the armed HEARTBEAT")
        mode = v.offboard_mode(cfg.gps)
        self.goto("offboard", f"request {v.mode_name(mode)}")
        self._mode_cmd_seq = tel.n_heartbeats     # only heartbeats handled after the request count
        if not (cfg.resume and v.in_mode(tel.heartbeat.custom_mode, mode)):
            self.set_mode(mode, what=f"set mode {v.mode_name(mode)}")
            self._wait_heartbeat_mode(mode, 3.0, "wait for the offboard mode in HEARTBEAT")
        self.offboard = mode
        self.in_control = True             # from now on leaving the mode or disarming ends the flight

    def _request_land(self, fatal=True, timeout_s=5.0):
        v = self.vehicle
        if v.profile.land_with_command:
            return self.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan,
                                what="land (MAV_CMD_NAV_LAND)", fatal=fatal, timeout_s=timeout_s)
        land = v.profile.land_mode()
        return self.set_mode(land, what=f"set mode {v.mode_name(land)}", fatal=fatal)

    def _land_sequence(self) -> None:
        tel = self.tel
        self.in_control = False
        self.goto("land")
        if not self.lockstep:
            # the HEARTBEAT showing the land mode can arrive before the COMMAND_ACK: stop on whichever comes first
            self.stop_stream_in_mode = self.vehicle.profile.land_mode()
        self._request_land()
        if not self.lockstep:
            # the autopilot lands by itself: no more setpoints (ArduPilot logs every one it ignores in LAND). A
            # lockstep bundled vehicle keeps getting its frame answers: they are only its clock ticks there
            self.streaming = False
        self.goto("wait_landed")
        # only a landed state reported after the LAND request counts: the last one may be from before lift-off
        # (EXTENDED_SYS_STATE comes at a few Hz), and a Ctrl-C just after take-off would disarm in the air
        n_reports = tel.n_landed_reports
        self._spin(lambda: (tel.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND and
                            tel.n_landed_reports > n_reports) or not tel.armed,
                   self.cfg.land_timeout_s, "wait for landed", vehicle_time=True)
        self.say(f"landed at z={tel.state[Z]:.2f} m (landed_state {tel.landed_name})")
        if tel.armed:
            self.goto("disarm")
            c = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, what="disarm", fatal=False)
            if c.accepted:
                self._spin(lambda: not tel.armed, 5.0, "wait for the disarmed HEARTBEAT")
            elif not tel.armed:
                pass                                       # auto-disarmed meanwhile
            else:
                raise FlightAbort(f"disarm failed: {c.describe()}", land=False)
        self.streaming = False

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
            return self.airframe.thrust_max_N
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
    # puts the plan's braking in front of the reference's smoothing and delay)
    lag_xy = f.reference_lag_s + 5.0 * ctl.dt
    gov = FreezeGovernor(ctl, hold_s=hold, margin_m=cfg.freeze_margin_m, lag_xy_s=lag_xy,
                         tilt_max_rad=math.radians(g.tilt_max_deg))
    f.say(f"freeze guard: setpoints safe to hold for {hold:g} s (stop within {cfg.freeze_margin_m:g} m of the "
          f"target), x/y reaction {lag_xy * 1e3:.0f} ms" + ("; rates bounded to stay under "
          f"{math.degrees(gov.tilt_safe):.0f} deg" if cfg.output == "rates" else ""))
    return gov
