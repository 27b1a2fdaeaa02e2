"""The flight's event loop: poll the link, feed the telemetry / command / parameter clients, and on every new
telemetry sample run the controller and send exactly one setpoint (so a lockstep vehicle that waits for a
setpoint per step always gets one); safety checks (staleness, link guard, Ctrl-C, mode/arm changes by others)
run every iteration. `Flight` (flight.py) builds the state machine on top of it and owns the attributes used
here (set in Flight.__init__).
"""
from __future__ import annotations

import select
import time

from quadlink.core.mixer import mix
from quadlink.core.model import PSI
from quadlink.offboard.safety import FlightAbort

# one log row per controller tick (same leading columns as quadlink.sim.closedloop.LOG_COLUMNS, plus the phase and
# the normalized thrust actually sent)
LOG_COLUMNS = ("t", "phi", "p", "theta", "q", "psi", "r", "z", "vz", "x", "vx", "y", "vy",
               "U1", "U2", "U3", "U4", "w1", "w2", "w3", "w4",
               "s2", "s4", "s6", "s8", "sx", "sy", "z1", "z3", "z5", "z7", "ex", "ey",
               "phi_ref", "theta_ref", "psi_ref", "xr", "yr", "zr",
               "p_cmd", "q_cmd", "r_cmd", "thrust", "phase", "latency_us")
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


class EventLoop:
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

    def _iterate(self, wait_s: float) -> None:
        tel = self.tel
        conn = self.conn
        if self._backlog:
            # messages that arrived behind a completed sample: handled on the next pass, after the flight
            # logic has looked at that sample (see _spin), without waiting
            msgs, now = self._backlog, self._backlog_now
            self._backlog = None
        elif self._select_fd is not None:
            # wait here, then stamp the arrival *before* parsing, so the latency figures include the parse
            try:
                r, _, _ = select.select(self._select_fd, (), (), wait_s)
            except (OSError, ValueError):              # TCP peer gone (fileno -1): staleness will end it
                time.sleep(wait_s)
                r = ()
            now = self.clock()
            msgs = conn.poll(0.0) if r else ()
        else:
            msgs = conn.poll(wait_s)
            now = self.clock()
        if self.clock() >= self._next_heartbeat:
            self._send_heartbeat(self.clock())
        sampled = False
        if msgs:
            cmds, params = self.cmds, self.params
            last = {}                                  # msg id -> index of its last copy in this batch
            for j, b in enumerate(msgs):
                last[b._header.msgId] = j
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
                    if last[mid] > i and not getattr(self, "wall_clocked", False):
                        # a newer frame is already here (we were behind): answer only the newest one; a
                        # lockstep vehicle ignores answers to any frame but its current one (docs/sim_vehicle.md)
                        self.n_stale_frames += 1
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
                if why is None and self.phase in ("step", "hold") and self.target_abs is not None:
                    why = g.divergence(tel.state, self.start_xyz, self.target_abs)
                if why:
                    raise FlightAbort(why)
        if self.check_stale:
            age = min(tel.age_s(now), now - self._stale_from)
            if age > self.cfg.stale_s:
                raise FlightAbort(f"telemetry stale: no ATTITUDE/LOCAL_POSITION_NED for {age:.2f} s "
                                  f"(limit {self.cfg.stale_s:g} s) -- vehicle or link lost")
        if self.intr is not None and self.intr.requested and self.phase in ("stream", "arm", "offboard", "step",
                                                                             "hold"):
            raise FlightAbort("interrupted (Ctrl-C)", code=130)
        if self.in_control:
            hb = tel.heartbeat
            if hb.seq > self._mode_cmd_seq:
                v = self.vehicle
                if not v.in_mode(hb.custom_mode, self.offboard):
                    self.in_control = False
                    raise FlightAbort(f"the vehicle left {v.mode_name(self.offboard)}"
                                      f" (now {v.mode_name(hb.custom_mode)}): a pilot, GCS or "
                                      f"failsafe took over; not fighting it", land=False)
                if not hb.armed:
                    self.in_control = False
                    raise FlightAbort("the vehicle disarmed in flight", land=False)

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
        if not self.streaming:
            return
        tel = self.tel
        st = tel.state
        t = tel.t_s
        ctl = self.ctl
        out = self.cfg.output
        enc = self.encoder
        if self._pending_step is not None:
            ctl.reset(st, self._pending_step, st[PSI] if self.cfg.yaw_rad is None else self.cfg.yaw_rad)
            self._pending_step = None
            self.step_t0 = t
            self.next_tick_t = -1.0
        if t + 1e-9 >= self.next_tick_t:
            self.next_tick_t = (self.next_tick_t + self.dt) if self.next_tick_t >= 0 and \
                t - self.next_tick_t < self.dt else t + self.dt
            t_ms = tel.att_ms
            if out == "actuator":
                if tel.rotor_ms == t_ms:               # bundled sim: measured rotor speeds of this frame
                    ro = tel.rotor
                    self.omega = ro[1] + ro[3] - ro[0] - ro[2]
                u = ctl.update(st, self.omega)
                w = mix(u[0], u[1], u[2], u[3], self.coeffs)
                self.omega = w[1] + w[3] - w[0] - w[2]
                msg = enc.actuator(t_ms * 1000, u)
                pc = (0.0, 0.0, 0.0)
            else:
                phi_d, th_d, psi_d, u1 = ctl.update_position(st)
                u = ctl.update_attitude(st, 0.0, phi_d, th_d, psi_d, u1)   # the filter + eq (25) rates
                w = mix(u[0], u[1], u[2], u[3], self.coeffs)
                if out == "attitude":
                    ar = ctl.attitude_ref
                    msg = enc.attitude(t_ms, ar[0], ar[1], ar[2], u1)
                else:
                    rc = ctl.rate_command
                    msg = enc.rates(t_ms, rc[0], rc[1], rc[2], u1)
                pc = ctl.rate_command
            self.last_msg = msg
            self.conn.send(msg)
            tx = self.clock()
            self.n_ticks += 1
            pr = ctl.position_ref
            ar = ctl.attitude_ref
            lat = (tx - tel.rx_wall) * 1e6
            if self.tick_hook is not None:
                self.tick_hook(tel.rx_wall, tx)
            if self.phase == "hold" and self.arrived_t is not None and \
                    t - max(self.arrived_t + LOG_FULL_HOLD_S, self.step_t0 + self.cfg.min_step_s) > 0:
                # long holds (soak): no rows after the first LOG_FULL_HOLD_S of the hold, so memory stays flat
                self.n_setpoints += 1
                return
            self.buf.append(t)
            self.buf.extend(st)
            self.buf.extend(u)
            self.buf.extend(w)
            self.buf.extend(ctl.s)
            self.buf.extend(ctl.e)
            self.buf.extend(ar)
            self.buf.extend((pr[0], pr[3], pr[6], pc[0], pc[1], pc[2], enc.thrust, PHASE_CODE[self.phase], lat))
        else:
            self.conn.send(self.last_msg)              # one setpoint per sample (lockstep), same content
        self.n_setpoints += 1

