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

from quadlink.control.protocol import BodyWrench, Reference
from quadlink.core.mixer import mix
from quadlink.core.state import VehicleState
from quadlink.sim.monitor import EXIT_INTERRUPTED
from quadlink.core.model import PSI, VZ, Z
from quadlink.offboard.safety import FlightAbort
from quadlink.offboard.yaw import follow_heading, restart_heading

LIFTOFF_M = 0.05           # a step that started on the ground has lifted off this far above its start
LANDED_ON_GROUND = 1       # MAV_LANDED_STATE_ON_GROUND
SPIN_S = 0.0007            # wall-clocked ticks: sleep until this long before the deadline, then spin
WATCHED_PHASES = ("stream", "arm", "offboard", "step", "hold")   # where the tick-rate watchdog lands
STALL_PERIODS = 5          # a gap of more than this many control periods between ticks ...
STALL_WAIT_MAX_S = 0.3     # after a stall, wait at most this long [s, wall] for a fresh sample
STALL_MIN_S = 0.1          # ... and more than this [s of vehicle time] is a stall (a busy machine's hiccup is not)
RECV_FIRST_S = 20e-6       # a select that returned within this found its frame queued: read first next time



def restart(ctl, state, target_xyz, yaw_rad) -> None:
    """Restart the controller at the model 12-list `state`: the SMC cascade's start(); any other Controller
    through the protocol, reset(VehicleState, Reference)."""
    if hasattr(ctl, "start"):
        ctl.start(state, target_xyz, yaw_rad)
        restart_heading(ctl, state)                  # a shaped heading restarts at the measured yaw rate (yaw.py)
    else:
        ctl.reset(VehicleState.from_model(state), Reference(tuple(target_xyz), yaw_rad=yaw_rad))


def tilt_for_heading(phi: float, theta: float, dpsi: float):
    """(phi, theta) giving the same world thrust direction in a heading turned by -dpsi: the thrust axis in the
    heading frame n = (c_phi s_theta, -s_phi, c_phi c_theta) (controller.update_position), rotated by dpsi."""
    if dpsi == 0.0:
        return phi, theta
    cp = math.cos(phi)
    nx, ny, nz = cp * math.sin(theta), -math.sin(phi), cp * math.cos(theta)
    c, s = math.cos(dpsi), math.sin(dpsi)
    nx, ny = c * nx - s * ny, s * nx + c * ny
    return math.asin(max(-1.0, min(1.0, -ny))), math.atan2(nx, nz)


# one log row per controller tick (same leading columns as quadlink.sim.closedloop.LOG_COLUMNS, plus the phase and
# the normalized thrust actually sent)
LOG_COLUMNS = ("t", "phi", "p", "theta", "q", "psi", "r", "z", "vz", "x", "vx", "y", "vy",
               "U1", "U2", "U3", "U4", "w1", "w2", "w3", "w4",
               "s2", "s4", "s6", "s8", "sx", "sy", "z1", "z3", "z5", "z7", "ex", "ey",
               "phi_ref", "theta_ref", "psi_ref", "xr", "yr", "zr",
               "p_cmd", "q_cmd", "r_cmd", "thrust", "phase", "latency_us", "t_tick", "horizon_s")
NCOL = len(LOG_COLUMNS)

EXIT_DUPLICATE_ID = 3       # `quadlink fly` exit status: one system/component id from two addresses (sources.py)
PREARM_PHASES = ("wait_heartbeat", "detect", "configure", "wait_telemetry", "preflight", "stream")
SOURCES_UNCHECKED = ("land", "wait_landed", "disarm", "done", "abort")   # already landing / over
PHASES = ("wait_heartbeat", "detect", "configure", "wait_telemetry", "preflight", "stream", "arm", "offboard",
          "step", "hold", "land", "wait_landed", "disarm", "done", "abort")
PHASE_CODE = {p: i for i, p in enumerate(PHASES)}
# The per-tick log (report internals) covers the step and the first LOG_FULL_HOLD_S of the hold (and at least
# min_step_s from the step start); later hold ticks are not logged: a 30-minute hold would otherwise keep
# 45 doubles x 250 Hz = 90 kB/s in memory (found by bench/soak.py; 1 row/s still grew ~20 KiB/min plus
# array reallocation steps of MBs; docs/reliability.md).
LOG_FULL_HOLD_S = 30.0


def _last_of(msgs, mid: int, i: int):
    """The last message with id mid in msgs after index i, or None (looked up only when a sample completes)."""
    for k in range(len(msgs) - 1, i, -1):
        m = msgs[k]
        if m._header.msgId == mid:
            return m
    return None


class EventLoop:
    step_t0: float | None                 # vehicle time the current leg started (set by the loop at its first tick)
    in_control: bool                      # quadlink holds the vehicle in its offboard mode (Flight sets it)
    streaming: bool                       # setpoints go out every tick
    _pending_step: tuple | None           # the leg's absolute paper target until the loop restarts the controller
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
        t_hb = self.clock()
        if t_hb >= self._next_heartbeat:
            self._send_heartbeat(t_hb)
        sampled = False
        if msgs:
            cmds, params = self.cmds, self.params
            for i, m in enumerate(msgs):
                mid = m._header.msgId
                if mid == 0:
                    self.sources.note(m, now)          # same ids from two addresses (sources.py)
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
                            not getattr(self, "wall_clocked", False):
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
                why = g.link_problem()
                if why is None and self.phase in ("step", "hold") and self.div_ref is not None:
                    why = g.divergence(tel.state, *self.div_ref)      # (leg start, target): flight.py
                if why:
                    raise FlightAbort(why)
        if self.check_stale:
            age = min(tel.age_s(now), now - self._stale_from)
            if age > self.cfg.stale_s:
                raise FlightAbort(f"telemetry stale: no ATTITUDE/LOCAL_POSITION_NED for {age:.2f} s "
                                  f"(limit {self.cfg.stale_s:g} s) -- vehicle or link lost")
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
        if self.wall_clocked:
            self.vclock.observe(tel.t_s, tel.rx_wall)
            if self.vclock.ready:
                self.sched.align(tel.rx_wall, self.vclock)     # tick phase just after the arrivals (clock.py)
            return
        if not self.streaming:
            return
        # frames (lockstep): the frame is the clock -- one setpoint per frame, a new one every control period
        st, t = tel.state, tel.t_s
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
            msg = self.last_msg
            if hasattr(msg, "time_boot_ms"):
                msg.time_boot_ms = int(round(t * 1000.0))
            else:
                msg.time_usec = int(round(t * 1000.0)) * 1000
            self.conn.send(msg)
        self.n_setpoints += 1

    def _start_step(self, st, t: float) -> None:
        restart(self.ctl, st, self._pending_step, st[PSI] if self.yaw_ref is None else self.yaw_ref)
        self._pending_step = None
        self.step_t0 = t
        # a step that starts on the ground: until lift-off (LIFTOFF_M up) the rates output steers the autopilot's
        # integrated attitude target, not the measured attitude (the rates branch of _control)
        self.liftoff_z = st[Z] + LIFTOFF_M if self.tel.landed_state == LANDED_ON_GROUND else None
        self.ground_tilt = (st[0], st[2])          # rates output on the ground: the autopilot's integrated target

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
        if self._pending_step is not None:
            self.predictor.propagate(tel.state, tel.t_s, t_eff, self._pstate)
            self._start_step(self._pstate, t_eff)
        elif stalled and self.phase in ("step", "hold"):
            # we were stalled (stopped, starved): resume from the measured state, do not catch up
            self.predictor.propagate(tel.state, tel.t_s, t_eff, self._pstate)
            ctl = self.ctl
            restart(ctl, self._pstate, ctl.target, ctl.yaw_target)
            if self.freeze is not None:                      # consistent references, envelope braking
                self.freeze.recover(ctl, self._pstate)
            self.n_stalls += 1
            self.max_stall_s = max(self.max_stall_s, t_eff - last)
            if self.n_stalls <= 3:
                self.say(f"control resumed after {t_eff - last:.2f} s without ticks: restarting the reference "
                         f"from the measured state (no catch-up)")
        else:
            self.predictor.propagate(tel.state, tel.t_s, t_eff, self._pstate)
        why = self.watchdog.tick(t_eff)
        if why and self.phase in WATCHED_PHASES:
            raise FlightAbort(why)
        self._control(self._pstate, tel.t_s, t_eff, tel.rx_wall)
        sched.sent(self.clock())
        self.n_setpoints += 1

    def _control(self, st, t_sample: float, t_eff: float, rx_wall: float) -> None:
        """One controller tick on state st (valid at t_eff); sends the setpoint and logs the row."""
        tel = self.tel
        ctl = self.ctl
        ref = self.path_reference(t_eff) if self._traj is not None else None   # a trajectory leg (flight.py)
        if not hasattr(ctl, "update_position"):          # any other Controller: through the protocol
            return self._control_protocol(st, t_sample, t_eff, rx_wall, ref)
        if ref is not None:                              # unshaped reference + its derivatives (feed-forward)
            ctl.track = (ref.position_m, ref.velocity_m_s, ref.acceleration_m_s2)
            ctl.yaw_target = ref.yaw_rad
        out = self.cfg.output
        enc = self.encoder
        t_ms = int(round(t_eff * 1000.0))
        if out == "actuator":
            if tel.rotor_ms == tel.att_ms:              # bundled sim: measured rotor speeds of this frame
                ro = tel.rotor
                self.omega = ro[1] + ro[3] - ro[0] - ro[2]
            u = ctl.step(st, self.omega) if hasattr(ctl, "start") else ctl.update(st, self.omega)
            w = mix(u[0], u[1], u[2], u[3], self.coeffs)
            self.omega = w[1] + w[3] - w[0] - w[2]
            msg = enc.actuator(t_ms * 1000, u)
            pc = (0.0, 0.0, 0.0)
        else:
            if self.freeze is not None and ref is None:      # setpoints safe to hold through a freeze
                self.freeze.apply(ctl)
            if hasattr(ctl, "filt_phi"):                     # the tilt filters turn with the heading (yaw.py)
                follow_heading(ctl, st[PSI])
            phi_d, th_d, psi_d, u1 = ctl.update_position(st)
            u = ctl.update_attitude(st, 0.0, phi_d, th_d, psi_d, u1)   # the filter + eq (25) rates
            w = mix(u[0], u[1], u[2], u[3], self.coeffs)
            tm = self.tmap
            # an autopilot that divides the thrust by cos(lean) itself (ArduPilot ATC_ANGLE_BOOST) gets the
            # thrust before that division (U1 of eq (41) already has it)
            boost = max(math.cos(st[0]) * math.cos(st[2]), 0.1) if self.autopilot_boosts else 1.0
            fz_guard = self.freeze if ref is None else None
            obs = ctl.obs_tr if getattr(ctl, "observe", False) else None   # eso laws: thrust scale kappa_hat
            kap = obs.kappa if obs is not None else 1.0
            if out == "attitude":
                ar = ctl.attitude_ref
                tilt = (ar[0], ar[1])
                if fz_guard is not None:                     # what is sent must be safe to hold (freeze.py)
                    ph_c, th_c, u1 = fz_guard.clamp_command(ctl, st, ar[0], ar[1], u1, scale=kap)
                    tilt = (ph_c, th_c)
            elif fz_guard is not None:
                u1 = fz_guard.clamp_command(ctl, st, st[0], st[2], u1, tilt=False, scale=kap)[2]
            u1_wire = tm.setpoint(u1 * boost) / enc.inv_thrust_max if tm is not None else u1
            if out == "attitude":
                # the position loop tilts in the heading it measured; the autopilot builds the thrust direction
                # from the whole quaternion, i.e. with the yaw we send: re-express the tilt for that yaw
                phi_s, th_s = tilt_for_heading(tilt[0], tilt[1], st[PSI] - ar[2])
                msg = enc.attitude(t_ms, phi_s, th_s, ar[2], u1_wire)
                sp = (phi_s, th_s, ar[2])
                pc = ctl.rate_command
            elif self.rate_inv is not None:
                # a known P rate loop (RotorPy): the rates that give the attitude SMC's angular acceleration
                inv, fz = self.rate_inv, self.freeze
                if fz is not None and inv.hold_s != fz.hold_s:
                    inv.set_freeze(fz.hold_s, fz.tilt_safe)
                pc = inv.command(st, (u[1], u[2], u[3]))
                if fz is not None and ref is None:           # held through a freeze: not carried off (ratecmd.py)
                    we = inv.held_rates(st, pc)
                    wb = fz.rate_bound_xy(we[0], we[1], st, ctl.target, fz.xy_brake(ctl))
                    if wb != we:
                        pc = inv.command_for_held(st, wb) + (pc[2],)
                msg = enc.rates(t_ms, pc[0], pc[1], pc[2], u1_wire)
                sp = pc
            else:
                # the filtered reference's rates plus our attitude P loop (k_att, not eq (25)'s alpha: the
                # autopilot's rate loop, not the paper's SMC, follows these)
                rc, e, g = ctl.rate_command, ctl.e, ctl.gains
                ka, ky = self.k_att, self.k_yaw
                # + the heading's turn: a world-fixed thrust direction seen from a heading turning at r moves as
                # phi' = r theta, theta' = -r phi (the filtered reference only follows it with its lag)
                ar, r_now = ctl.attitude_ref, st[5]
                # a step that started on the ground, until lift-off: the vehicle cannot tilt there and the autopilot
                # integrates the rates sent into its attitude target (ArduPilot input_rate_bf_roll_pitch_yaw), which
                # it flies at lift-off: our P loop on the measured (level) tilt wound that target up beyond the
                # reference, and a freeze at lift-off held it (45 deg, 5 m off the path). There quadlink integrates
                # what it sent (ground_tilt), steers *that* to the reference tilt, and the freeze bounds see it
                gt = None
                if self.liftoff_z is not None:
                    if st[Z] < self.liftoff_z:
                        gt = self.ground_tilt
                    else:
                        self.liftoff_z = None
                sb = st
                if gt is None:
                    pc = (rc[0] + (ka - g.alpha_roll_1_s) * e[0] + r_now * ar[1],
                          rc[1] + (ka - g.alpha_pitch_1_s) * e[1] - r_now * ar[0],
                          rc[2] + (ky - g.alpha_yaw_1_s) * e[2])
                else:
                    pc = (rc[0] + ka * (ar[0] - gt[0]), rc[1] + ka * (ar[1] - gt[1]),
                          rc[2] + (ky - g.alpha_yaw_1_s) * e[2])
                    sb = list(st)
                    sb[0], sb[2] = gt
                if self.freeze is not None:                  # a held rate must not carry it off or tip it
                    fz = self.freeze
                    pq = fz.rate_bound_xy(pc[0], pc[1], sb, ctl.target, fz.xy_brake(ctl)) if ref is None else pc
                    pc = fz.rate_bound(pq[0], pq[1], sb[0], sb[2]) + (pc[2],)
                if gt is not None:
                    self.ground_tilt = (gt[0] + pc[0] * self.dt, gt[1] + pc[1] * self.dt)
                msg = enc.rates(t_ms, pc[0], pc[1], pc[2], u1_wire)
                sp = pc
            if tm is not None:
                u1_sent = tm.force(enc.thrust) / boost      # the U1 [N] the setpoint as sent stands for
                self.predictor.record(t_eff, sp, u1_sent)
                if self.hover_est is not None:
                    self.hover_est.command(enc.thrust)
                if obs is not None:
                    # the observer must predict with the thrust that went out (after the freeze guard and the
                    # 0..1 clip), not the law's: told the unclipped U1 it reads the missing thrust as a weak vehicle
                    # and walks kappa_hat down to its bound (a -20 % hover throttle without the hover estimate
                    # diverged that way); same attitude as the controller's predict of this tick
                    obs.predict(st, u1_sent)
        self.last_msg = msg
        self.conn.send(msg)
        tx = self.clock()
        self.n_ticks += 1
        lat = (tx - rx_wall) * 1e6
        if self.tick_hook is not None:
            self.tick_hook(rx_wall, tx)
        if self.phase == "hold" and self.arrived_t is not None and \
                t_sample - max(self.arrived_t + LOG_FULL_HOLD_S, self.step_t0 + self.cfg.min_step_s) > 0:
            return                  # long holds (soak): no rows after the first LOG_FULL_HOLD_S of the hold
        ms = tel.state              # the log holds the *measured* sample (metrics come from telemetry)
        # s2..sy, z1..ey, phi_ref..psi_ref, xr yr zr: the first 18 of the SMC's internals (the log columns'
        # order, quadlink.control.controller.SMC_INTERNALS), not its attributes; the row in one extend
        iv = ctl.internals_values()
        self.buf.extend((t_sample, *ms, *u, *w, *iv[:18], pc[0], pc[1], pc[2], enc.thrust, PHASE_CODE[self.phase],
                         lat, t_eff, t_eff - t_sample))

    def _control_protocol(self, st, t_sample: float, t_eff: float, rx_wall: float, ref=None) -> None:
        """One tick of a Controller (quadlink.control.protocol, e.g. the PID) whose output stage is the flight's
        output: update(VehicleState, Reference, t) -> Command -> encoder; the log row from its internals()."""
        tel, ctl, enc = self.tel, self.ctl, self.encoder
        t_ms = int(round(t_eff * 1000.0))
        if tel.rotor_ms == tel.att_ms:                  # bundled sim: measured rotor speeds of this frame
            ro = tel.rotor
            self.omega = ro[1] + ro[3] - ro[0] - ro[2]
        if ref is None:
            ref = Reference(tuple(ctl.target), yaw_rad=ctl.yaw_target)
        cmd = ctl.update(VehicleState.from_model(st, t_eff, self.omega), ref, t_eff)
        iv = dict(zip(ctl.internals_names, ctl.internals_values()))
        nan = math.nan
        msg = enc.fill(t_ms, cmd)            # the flight output's encoder (quadlink.outputs; stage = cmd's type)
        if type(cmd) is BodyWrench:
            u = (cmd.thrust_N,) + tuple(cmd.torque_N_m)
        else:
            u = (cmd.thrust_N, iv.get("U2_N_m", nan), iv.get("U3_N_m", nan), iv.get("U4_N_m", nan))
        w = mix(u[0], *(0.0 if v != v else v for v in u[1:]), self.coeffs)  # type: ignore[call-arg]  # u2..u4
        self.omega = w[1] + w[3] - w[0] - w[2]
        self.last_msg = msg
        self.conn.send(msg)
        tx = self.clock()
        self.n_ticks += 1
        if self.tick_hook is not None:
            self.tick_hook(rx_wall, tx)
        if self.phase == "hold" and self.arrived_t is not None and \
                t_sample - max(self.arrived_t + LOG_FULL_HOLD_S, self.step_t0 + self.cfg.min_step_s) > 0:
            return
        self.buf.append(t_sample)
        self.buf.extend(tel.state)
        self.buf.extend(u)
        self.buf.extend(w)
        self.buf.extend(iv.get(k, nan) for k in _INTERNALS_OF_LOG)
        self.buf.extend((enc.thrust, PHASE_CODE[self.phase], (tx - rx_wall) * 1e6, t_eff, t_eff - t_sample))


# LOG_COLUMNS s2 .. r_cmd filled from a Controller's internals() (NaN where it has no such signal)
_INTERNALS_OF_LOG = ("s2_rad_s", "s4_rad_s", "s6_rad_s", "s8_m_s", "sx_m_s", "sy_m_s", "z1_rad", "z3_rad", "z5_rad",
                     "z7_m", "ex_m", "ey_m", "phi_ref_rad", "theta_ref_rad", "psi_ref_rad", "x_ref_m", "y_ref_m",
                     "z_ref_m", "p_cmd_rad_s", "q_cmd_rad_s", "r_cmd_rad_s")
