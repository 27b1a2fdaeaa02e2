"""The flight's event loop: poll the link, feed the telemetry / command / parameter clients, and on every new
telemetry sample run the controller and send exactly one setpoint (so a lockstep vehicle that waits for a
setpoint per step always gets one); safety checks (staleness, link guard, Ctrl-C, mode/arm changes by others)
run every iteration. `Flight` (flight.py) builds the state machine on top of it and owns the attributes used
here (set in Flight.__init__).
"""
from __future__ import annotations

import math
import select
import time

from quadlink.control.protocol import Reference
from quadlink.link import mavlink
from quadlink.core.state import VehicleState
from quadlink.sim.monitor import EXIT_INTERRUPTED
from quadlink.core.model import PSI, VZ, Z
from quadlink.offboard.safety import FlightAbort
from quadlink.offboard.yaw import restart_heading
from quadlink.offboard.tick import (  # noqa: F401  (re-exported: the tick's log row and the phases)
    EXIT_DUPLICATE_ID, LOG_COLUMNS, LOG_FULL_HOLD_S, NCOL, PHASE_CODE, PHASES, PREARM_PHASES, SOURCES_UNCHECKED,
    ControlTick, tilt_for_heading)
from quadlink.offboard.liftoff import LIFTOFF_M   # one value: a ground step's lift-off height [m]
from quadlink.offboard.compensate import observe_delay, z_switch_for_link

SPIN_S = 0.0007            # wall-clocked ticks: sleep until this long before the deadline, then spin
WATCHED_PHASES = ("stream", "arm", "offboard", "step", "hold")   # where the tick-rate watchdog lands
STAMP_SLIP_S = 0.02        # reads that took longer than this after their arrival stamp are stamped after them
UNFLOWN_STREAM_PHASES = ("stream", "arm", "offboard")     # streaming before the step; _wall_tick, _setpoints_flown
STALL_PERIODS = 5          # a gap of more than this many control periods between ticks ...
STALL_WAIT_MAX_S = 0.3     # after a stall, wait at most this long [s, wall] for a fresh sample
STALL_MIN_S = 0.1          # ... and more than this [s of vehicle time] is a stall (a busy machine's hiccup is not)
RECV_FIRST_S = 20e-6       # a select that returned within this found its frame queued: read first next time
STALE_S = 0.5              # the staleness limit without --stale-s [s, wall] ...
# ... and on a lockstep vehicle: its default --lockstep-timeout, after which it free-runs; before it a gap in its
# frames only means the host did not schedule it (its clock waited with it)
LOCKSTEP_STALE_S = 1.0


def restart(ctl, state, target_xyz, yaw_rad) -> None:
    """Restart the controller at the model 12-list `state`: the SMC cascade's start(); any other Controller
    through the protocol, reset(VehicleState, Reference)."""
    if hasattr(ctl, "start"):
        ctl.start(state, target_xyz, yaw_rad)
        restart_heading(ctl, state)                  # a shaped heading restarts at the measured yaw rate (yaw.py)
    else:
        ctl.reset(VehicleState.from_model(state), Reference(tuple(target_xyz), yaw_rad=yaw_rad))


def _last_of(msgs, mid: int, i: int):
    """The last message with id mid in msgs after index i, or None (looked up only when a sample completes)."""
    for k in range(len(msgs) - 1, i, -1):
        m = msgs[k]
        if m._header.msgId == mid:
            return m
    return None


class EventLoop(ControlTick):
    step_t0: float | None                 # vehicle time the current leg started (set by the loop at its first tick)
    in_control: bool                      # quadlink holds the vehicle in its offboard mode (Flight sets it)
    streaming: bool                       # setpoints go out every tick
    _pending_step: tuple | None           # the leg's absolute paper target until the loop restarts the controller
    _rtt_bounded: float | None = None     # the round trip the z slope bound last saw (_wall_tick)
    link_sample_interval_s: float | None  # compensate.z_switch_for_link
    # ------------------------------------------------------------------ event loop
    def _spin(self, done, timeout_s: float, what: str, *, vehicle_time: bool = False):
        """Run the loop until done() is truthy; FlightAbort(what) after timeout_s (wall, or vehicle time)."""
        clock = self.clock
        start_wall = clock()
        start_t = self.tel.t_s
        tel = self.tel
        seen = None
        while True:
            # Against the bundled vehicle, while streaming, the flight logic looks at the world only right after
            # it has answered a frame. Every command then goes out right behind setpoint k and the lockstep vehicle
            # handles it at t_k + one period, whatever the datagram batching: two runs are identical
            # (docs/sim_vehicle.md "Determinism"). Elsewhere (real autopilots) conditions are checked every pass.
            if not (self.deterministic and self.streaming) or tel.n_samples != seen:
                seen = tel.n_samples
                r = done()
                if r:
                    return r
            now = clock()
            if vehicle_time and start_t >= 0:
                if tel.t_s - start_t > timeout_s:
                    raise FlightAbort(f"{what}: not done after {timeout_s:g} s of vehicle time")
                if now - start_wall > max(60.0, 3 * timeout_s):
                    raise FlightAbort(f"{what}: not done after {now - start_wall:.0f} s of wall time")
            elif now - start_wall > timeout_s:
                raise FlightAbort(f"{what}: not done after {timeout_s:g} s")
            self._iterate(0.0 if self._backlog else 0.002 if tel._att_new else 0.05)
            if self.stop_stream_in_mode is not None and self.streaming:
                hb = tel.heartbeat
                if hb is not None and self.vehicle.in_mode(hb.custom_mode, self.stop_stream_in_mode):
                    self.streaming = False     # the vehicle shows it is landing: the ACK may still be on its way
            if self.wall_clocked and self.streaming:
                self._wall_tick()

    def _readable(self, wait_s: float):
        """select() on the link for up to wait_s: the readable fds, () on a timeout."""
        try:
            return select.select(self._select_fd, (), (), wait_s)[0]
        except (OSError, ValueError):              # TCP peer gone (fileno -1): staleness will end it
            time.sleep(wait_s)
            return ()

    def _iterate(self, wait_s: float) -> None:
        tel = self.tel
        conn = self.conn
        if self._backlog:
            # messages that arrived behind a completed sample: handled on the next pass, after the flight
            # logic has looked at that sample (see _spin), without waiting
            msgs, now = self._backlog, self._backlog_now
            self._backlog = None
        elif self._select_fd is not None and not self.wall_clocked:
            # lockstep / frame-driven: when the last frame was already queued as we came to wait for it (the
            # vehicle ran on this core while our sendto returned), read first and wait only if nothing is: the
            # select could only have said "readable". When frames come later (the vehicle on the other core),
            # select first, as before: a read first would be one failed recvfrom more per step.
            msgs = conn.poll(0.0) if self._recv_first else ()
            if msgs:
                now = self.clock()
            else:
                t0 = self.clock()
                r = self._readable(wait_s)
                now = self.clock()
                self._recv_first = now - t0 < RECV_FIRST_S
                msgs = conn.poll(0.0) if r else ()
        elif self._select_fd is not None:
            if self.wall_clocked and self.streaming:
                # sleep only until just before the next tick's deadline (_wall_tick spins the rest)
                wait_s = min(wait_s, max(0.0, self.sched.due_in(self.clock()) - SPIN_S))
            # wait here, then stamp the arrival *before* parsing, so the latency figures include the parse
            r = self._readable(wait_s)
            now = self.clock()
            msgs = conn.poll(0.0) if r else ()
        else:
            if self.wall_clocked and self.streaming:
                wait_s = min(wait_s, max(0.0, self.sched.due_in(self.clock()) - SPIN_S))
            msgs = conn.poll(wait_s)
            now = self.clock()
        if self.wall_clocked and msgs:
            # never act on a backlog: take everything queued now; the last complete sample is the freshest
            for _ in range(64):
                more = conn.poll(0.0)
                if not more:
                    break
                msgs = msgs + more
            later = self.clock()
            if later - now > STAMP_SLIP_S:
                # stopped or descheduled between the stamp and the reads (a SIGSTOP there): what was read may have
                # arrived at any time up to now, and a stamp from before would make those samples look younger than
                # they are -- the vehicle clock (its least-delayed offset) then ran ahead by the stop, a 0.6 s freeze
                # read as 1.2 s without ticks and the tick-rate watchdog landed (1 of 4 quiet flights, session 14)
                now = later
        t_hb = self.clock()
        if t_hb >= self._next_heartbeat:
            self._send_heartbeat(t_hb)
        sampled = False
        if msgs:
            cmds, params = self.cmds, self.params
            for i, m in enumerate(msgs):
                mid = m._header.msgId
                if mid == 0:
                    self.sources.note(m, now, tel.target_system)   # the vehicle's ids from two addresses
                try:
                    tel.handle(m, now)
                    if cmds is not None and mid == 77:
                        cmds.handle(m, now)
                    elif params is not None and mid == 22:
                        params.handle(m, now)
                    elif mid == 111 and self.guard is not None:
                        self.guard.handle(m, now)
                except Exception as e:      # noqa: BLE001 - one bad message must not end the flight
                    self.handler_errors += 1
                    if self.handler_errors <= 3:
                        self.say(f"warning: {m.get_type()} handler error {type(e).__name__}: {e}")
                if (mid == 32 or mid == 30) and tel.take_sample(now):
                    newest = _last_of(msgs, mid, i)            # the batch's last copy of this message, if later
                    if newest is not None and newest.time_boot_ms > m.time_boot_ms and \
                            not getattr(self, "wall_clocked", False) and tel.would_take(newest, now):
                        # a newer frame is already here (we were behind): answer only the newest one; a
                        # lockstep vehicle ignores answers to any frame but its current one (docs/sim_vehicle.md)
                        self.n_stale_frames += 1
                        continue
                    if self.wall_clocked:
                        self._on_sample()
                        sampled = True
                        continue
                    # a sample is complete: answer it now, and keep what came behind it for the next pass, so
                    # the flight logic sees exactly what the vehicle sent up to this frame
                    self._on_sample()
                    sampled = True
                    if i + 1 < len(msgs):
                        self._backlog, self._backlog_now = msgs[i + 1:], now
                    break
        if not sampled and tel.take_sample(now):
            self._on_sample()
        if self.sources.conflict is not None and self.phase not in SOURCES_UNCHECKED:
            raise FlightAbort(("refused before arming: " if self.phase in PREARM_PHASES else "")
                              + self.sources.describe(), code=EXIT_DUPLICATE_ID)
        if self.cmds is not None:
            self.cmds.service(now)
        if self.params is not None:
            self.params.service(now)
        g = self.guard
        if g is not None and self.phase != "abort":
            g.service(now)
            if self.phase in ("stream", "arm", "offboard", "step", "hold"):
                # a lockstep vehicle's time waits for our answers: a wall-clock round trip (two processes'
                # scheduling on a loaded host) delays nothing it flies, so only a real-time link is judged on it
                why = None if self.lockstep else g.link_problem()
                if why is None and self.phase in ("step", "hold") and self.div_ref is not None:
                    why = g.divergence(tel.state, *self.div_ref)      # (leg start, target): flight.py
                if why:
                    raise FlightAbort(why)
        if self.check_stale:
            age = min(tel.age_s(now), now - self._stale_from)
            limit = self.cfg.stale_s
            if limit is None:
                limit = LOCKSTEP_STALE_S if self.lockstep else STALE_S
            if age > limit:
                raise FlightAbort(f"telemetry stale: no ATTITUDE/LOCAL_POSITION_NED for {age:.2f} s "
                                  f"(limit {limit:g} s) -- vehicle or link lost")
        if self.intr is not None and self.intr.requested and self.phase in ("stream", "arm", "offboard", "step",
                                                                             "hold"):
            raise FlightAbort("interrupted (Ctrl-C)", code=EXIT_INTERRUPTED)
        if self.in_control:
            hb = tel.heartbeat
            done = self._hb_passed                     # checked once per heartbeat, not on every loop pass
            if hb.seq > self._mode_cmd_seq and (done is None or done[0] is not hb or done[1] != self.offboard):
                v = self.vehicle
                if not v.in_mode(hb.custom_mode, self.offboard):
                    self.in_control = False
                    raise FlightAbort(f"the vehicle left {v.mode_name(self.offboard)}"
                                      f" (now {v.mode_name(hb.custom_mode)}): a pilot, GCS or "
                                      f"failsafe took over; not fighting it", land=False)
                if not hb.armed:
                    self.in_control = False
                    raise FlightAbort("the vehicle disarmed in flight", land=False)
                self._hb_passed = (hb, self.offboard)

    _recv_first = True         # frame-driven links: poll before select (_iterate) while frames are found queued
    stop_stream_in_mode: int | None = None    # custom_mode whose HEARTBEAT ends the setpoint stream (landing)
    _hb_passed = None          # (heartbeat, offboard mode) that passed the in-control checks of _iterate

    def tlog_clock_us(self) -> int:
        """.tlog timestamps on the vehicle's clock (anchored at our start time), so a lockstep flight replays in
        MAVExplorer with its real durations; before the first telemetry sample, the wall clock."""
        tel = self.tel
        if tel.n_samples == 0:
            return int(time.time() * 1e6)
        if self._tlog_anchor is None:
            self._tlog_anchor = time.time() - tel.t_s
        return int((self._tlog_anchor + tel.t_s) * 1e6)

    def _send_heartbeat(self, now: float) -> None:
        """Our own 1 Hz HEARTBEAT (ML-DOC heartbeat.md: every component sends one). It also tells a vehicle on
        the other end of a udpout/tcp link where we are before it has heard anything else from us. Wall clock:
        it never advances a lockstep vehicle (only setpoints do)."""
        self._next_heartbeat = now + 1.0
        self.conn.send(self._hb_msg)

    # ------------------------------------------------------------------ control tick
    def _on_sample(self) -> None:
        """A complete telemetry sample is in tel.state (vehicle time tel.t_s)."""
        tel = self.tel
        if self.hover_est is not None and self.phase in ("step", "hold") and self.start_xyz is not None and \
                tel.state[Z] - self.start_xyz[2] > 0.3:
            st = tel.state
            self.hover_est.observe(tel.t_s, st[VZ], 1.0 if self.autopilot_boosts else
                                   math.cos(st[0]) * math.cos(st[2]))
        observe_delay(self)                              # fly --estimator-latency-ms auto (delayest.py)
        if self.wall_clocked:
            self.vclock.observe(tel.t_s, tel.rx_wall)
            if self.vclock.ready:
                self.sched.align(tel.rx_wall, self.vclock)     # tick phase just after the arrivals (clock.py)
            return
        if not self.streaming:
            return
        # frames (lockstep): the frame is the clock -- one setpoint per frame, a new one every control period
        st, t = tel.state, tel.t_s
        if self.predictor.sample_delay_s > 0.0:         # a late estimate (fly --estimator-latency-ms): to its stamp
            st = self.predictor.at_stamp(st, t, self._pstate, self._setpoints_flown())
        if self._pending_step is not None:
            self._start_step(st, t)
            self.next_tick_t = -1.0
        if t + 1e-9 >= self.next_tick_t:
            self.next_tick_t = (self.next_tick_t + self.dt) if self.next_tick_t >= 0 and \
                t - self.next_tick_t < self.dt else t + self.dt
            self._control(st, t, t, tel.rx_wall)
        else:
            # one setpoint per frame (lockstep), same content, stamped with this frame: a lockstep vehicle takes
            # only the answer to its current frame (docs/sim_vehicle.md "Lockstep protocol")
            self.resend_last(t)
        self.n_setpoints += 1

    def resend_last(self, t: float) -> None:
        """Send the last setpoint again, content unchanged, stamped with the vehicle time t [s] (the frame's)."""
        msg = self.last_msg
        if hasattr(msg, "time_boot_ms"):
            msg.time_boot_ms = int(round(t * 1000.0))
        else:
            msg.time_usec = int(round(t * 1000.0)) * 1000
        self.conn.send(msg)

    def resume_after_stall(self, st, stalled_s: float) -> None:
        """After stalled_s [s] without ticks: restart the reference from the measured state st (no catch-up), let
        the freeze guard recover, count the stall."""
        ctl = self.ctl
        restart(ctl, st, ctl.target, ctl.yaw_target)
        if self.freeze is not None:                      # consistent references, envelope braking
            self.freeze.recover(ctl, st)
        self.n_stalls += 1
        self.max_stall_s = max(self.max_stall_s, stalled_s)
        if self.n_stalls <= 3:
            self.say(f"control resumed after {stalled_s:.2f} s without ticks: restarting the reference "
                     f"from the measured state (no catch-up)")

    def _start_step(self, st, t: float) -> None:
        restart(self.ctl, st, self._pending_step, st[PSI] if self.yaw_ref is None else self.yaw_ref)
        self._pending_step = None
        self.step_t0 = t
        # a step that starts on the ground: until lift-off (LIFTOFF_M up) the rates output steers the autopilot's
        # integrated attitude target, not the measured attitude (the rates branch of _control)
        self.liftoff_z = st[Z] + LIFTOFF_M if self.tel.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND else None
        self.ground_tilt = (st[0], st[2])          # rates output on the ground: the autopilot's integrated target

    def _setpoints_flown(self) -> bool:
        """The vehicle flies our setpoints: we hold it in our offboard mode, or its last HEARTBEAT shows it armed in
        that mode (a resumed flight streaming into a vehicle that never left it). Else -- before the mode switch, in
        its own hold or landing mode -- the predictor coasts it (predict.Predictor.propagate)."""
        if self.in_control:
            return True
        hb, v = self.tel.heartbeat, self.vehicle
        if hb is None or v is None or not self.tel.armed:
            return False
        return v.in_mode(hb.custom_mode, v.offboard_mode(self.cfg.gps))

    def _wall_tick(self) -> None:
        """Wall-clocked (real-time vehicles): make the tick that is due, on the freshest sample, propagated to
        the time its setpoint acts; never a backlog, never a catch-up (clock.py)."""
        tel, sched, vc = self.tel, self.sched, self.vclock
        if tel.n_samples == 0 or not vc.ready:
            return
        now = self.clock()
        if sched.next_wall is None:
            sched.restart(now)
        d = sched.due_in(now)
        if d > SPIN_S:
            why = self.watchdog.check(vc.now(now))
            if why and self.phase in WATCHED_PHASES:
                raise FlightAbort(why)
            return
        while d > 0.0:                                  # the last part of the wait: spin to the deadline
            now = self.clock()
            d = sched.due_in(now)
        sched.started(now, vc)
        t_now = vc.now(now)
        rtt = self.guard.rtt_s if self.guard is not None else None
        if rtt is not None and rtt != self._rtt_bounded and self.link_sample_interval_s is not None:
            # the round trip moved (a link that slows down in flight): the z slope bound again, lowering only
            self._rtt_bounded = rtt
            z_switch_for_link(self, self.link_sample_interval_s)
        # t_now lags the vehicle by the downlink delay (the clock is fitted to arrivals), the setpoint needs the
        # uplink delay to get there: it acts at about t_now + the round trip
        t_eff = t_now + (min(rtt, 0.2) if rtt else 0.0)
        last = self._last_tick_t
        stalled = last is not None and t_eff - last > max(STALL_PERIODS * self.dt, STALL_MIN_S)
        if stalled and vc.excess_age(tel.t_s, tel.rx_wall) > self.backlog_s:
            # we were stopped and this sample came out of the queue: wait (a little) for news
            if self._stall_seen is None:
                self._stall_seen = now
            if now - self._stall_seen < STALL_WAIT_MAX_S:
                self.n_backlog_skips += 1
                return
        self._stall_seen = None
        self._last_tick_t = t_eff
        flown = self._setpoints_flown()
        if self._pending_step is not None:
            self.predictor.propagate(tel.state, tel.t_s, t_eff, self._pstate, flown)
            self._start_step(self._pstate, t_eff)
        elif stalled and self.phase in ("step", "hold"):
            # we were stalled (stopped, starved): resume from the measured state, do not catch up
            self.predictor.propagate(tel.state, tel.t_s, t_eff, self._pstate, flown)
            self.resume_after_stall(self._pstate, t_eff - last)
        else:
            self.predictor.propagate(tel.state, tel.t_s, t_eff, self._pstate, flown)
            if not flown and self.phase in UNFLOWN_STREAM_PHASES and self.start_xyz is not None:
                # a vehicle that does not fly our setpoints yet (a resumed flight beside AUTO.LOITER; the mode switch
                # not yet confirmed): the controller learns nothing from it -- its observer read the missing response
                # as a disturbance and walked the thrust to 1.0 in 1 s -- and streams the hold it would start with
                restart(self.ctl, self._pstate, self.start_xyz, self._pstate[PSI])
        why = self.watchdog.tick(t_eff)
        if why and self.phase in WATCHED_PHASES:
            raise FlightAbort(why)
        self._control(self._pstate, tel.t_s, t_eff, tel.rx_wall)
        sched.sent(self.clock())
        self.n_setpoints += 1
