"""The flight: a state machine with one log line per transition, over one event loop.

    wait_heartbeat -> detect -> configure (params, telemetry rates) -> wait_telemetry -> preflight
    -> stream (>= 1 s of vehicle time before any mode request, reference §1.2) -> arm -> offboard
    (PX4 OFFBOARD / ArduPilot GUIDED or GUIDED_NOGPS) -> step (fly to the target) -> hold -> land
    -> wait_landed -> disarm -> done

Event loop (`_spin`, in loop.py): poll the link (raw datagrams + parse_buffer in quadlink.link), feed telemetry,
COMMAND_ACK and PARAM_VALUE handlers, and on every new telemetry sample run the controller and send exactly
one setpoint (so a lockstep vehicle that waits for a setpoint per step always gets one). Commands never block
the stream: they are retried from the loop (commands.py). Safety checks run every iteration.

Where: this module keeps the commands, abort and landing; the set-up phases (connect, preflight, start) are
phases.py, the legs legs.py, the event loop and the control tick loop.py.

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
from quadlink.link.light import LIGHT_DECODE
from quadlink.core.model import Z, coefficients
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard import compensate, detect
from quadlink.offboard.commands import ACCEPTED, CommandClient
from quadlink.offboard.config import FlightResult, FlyConfig  # noqa: F401  (re-exported)
from quadlink.offboard.legs import LegsMixin
from quadlink.offboard.phases import FREEZE_HOLD_DEFAULT_S, NO_VEHICLE_HINT, SetupMixin, make_freeze_governor  # noqa: F401  (re-exported)
from quadlink.offboard.linkguard import LinkGuard
from quadlink.offboard.loop import LOG_COLUMNS, NCOL, PHASE_CODE, PHASES, PREARM_PHASES, EventLoop, restart  # noqa: F401  (LOG_COLUMNS, PHASE_CODE re-exported)
from quadlink.offboard.offboard import SetpointEncoder
from quadlink.offboard.params import ParamClient
from quadlink.offboard.sources import SourceWatch
from quadlink.offboard.safety import FlightAbort, Interrupt
from quadlink.offboard.telemetry import UNREAD_STREAMS, Telemetry
from quadlink.sim.monitor import EXIT_ABORTED, EXIT_INTERRUPTED, EXIT_OK, EXIT_REFUSED


_log = logging.getLogger("quadlink.offboard")


class Flight(SetupMixin, LegsMixin, EventLoop):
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
    def command(self, cmd: int, *params: float, what: str, timeout_s: float = 5.0, fatal: bool = True,
                achieved=None):
        """COMMAND_LONG and its ACK. `achieved()`: the command's effect seen in a HEARTBEAT handled after the
        send (armed, in the mode). It counts as success when every ACK was lost on a lossy link: the vehicle
        did it; retrying or aborting a flight the vehicle already started helps no one."""
        n_text = len(self.tel.statustexts)
        c = self.cmds.send(cmd, *params, now=self.clock())
        self._spin(lambda: c.done or (achieved is not None and achieved()), timeout_s, what)
        if not c.accepted and achieved is not None and achieved():
            self.cmds.settle(c, ACCEPTED)
            self.say(f"{what}: no COMMAND_ACK after {c.tries} tries, but the HEARTBEAT shows it done")
            return c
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
                            fatal=fatal, achieved=self._heartbeat_shows(lambda hb: v.in_mode(hb.custom_mode, mode)))

    def _heartbeat_shows(self, pred):
        """A predicate true once a HEARTBEAT handled after now satisfies `pred` (for command(achieved=))."""
        tel, n0 = self.tel, self.tel.n_heartbeats
        return lambda: tel.heartbeat is not None and tel.heartbeat.seq > n0 and pred(tel.heartbeat)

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
        self.conn.light_decode = LIGHT_DECODE     # the frame's telemetry as light messages (quadlink.link.light)
        # tcpin accepts several clients (fileno is the listening socket): let the link layer wait there
        self._select_fd = None if self.conn.endpoint.kind == "tcpin" else (self.conn.fileno(),)
        self._hb_msg = self.conn.mav.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                      mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      mavlink.MAV_STATE_ACTIVE)
        if cfg.signing_key is not None:
            # a packet whose signature does not verify is refused either way (quadlink.link.connection)
            self.conn.setup_signing(cfg.signing_key, cfg.signing_link_id, True,
                                    # once the vehicle proved the key (a signed HEARTBEAT picked it), unsigned
                                    # input is refused as with --require-signing: nothing unsigned is it
                                    allow_unsigned=None if cfg.require_signing else (
                                        lambda _mid: not self.tel.vehicle_signs),
                                    state=SigningState(cfg.signing_key, cfg.signing_timestamp_file),
                                    unsigned_peers=not cfg.require_signing)
            self.say(f"signing: on (link id {cfg.signing_link_id}); unsigned input "
                     f"{'refused' if cfg.require_signing else 'accepted'}, badly signed input refused")
            # a vehicle that proves the key is preferred to whoever speaks first unsigned (detect.VehiclePicker)
            self.tel.picker = detect.VehiclePicker(prefer_signed=True)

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
                     stale_frames_skipped=self.n_stale_frames, vehicle_signs=self.tel.vehicle_signs,
                     unsigned_dropped_after_pick=self.tel.unsigned_dropped)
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
            c = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, what="disarm", fatal=False,
                             achieved=self._heartbeat_shows(lambda hb: not hb.armed))
            if c.accepted:
                self._spin(lambda: not tel.armed, 5.0, "wait for the disarmed HEARTBEAT")
            elif not tel.armed:
                pass                                       # auto-disarmed meanwhile
            else:
                raise FlightAbort(f"disarm failed: {c.describe()}", land=False)
        self.streaming = False
