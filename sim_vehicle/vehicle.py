"""The vehicle: links, message dispatch (one handler per message type), the control/physics step, real-time loop.

Time: physics steps of `step_us` (1000 us = 1 kHz); the onboard control period is `period_steps` physics steps
(round(physics_hz / rate_hz)); `t_us` (simulated time) is the only clock any MAVLink timestamp uses.
Loops: real time (`--speedup F`, F = 0 as fast as possible) here, lockstep in sim_vehicle.lockstep.
"""
from __future__ import annotations

import time

from quadlink.link import MavConnection, SigningState, TlogWriter
from quadlink.link import mavlink as ml
from quadlink.link.light import SETPOINT_LIGHT_DECODE

from sim_vehicle import setpoints as spm
from sim_vehicle.config import DEFAULT_OUTS, Config  # noqa: F401 (re-exported: sim_vehicle.vehicle.Config)
from sim_vehicle.reporting import LOG_LINES_PER_S, REFUSAL_TEXTS_PER_S, Reporting  # noqa: F401 (re-exported)
from sim_vehicle.battery import Battery
from sim_vehicle.commands import Commands
from sim_vehicle.modes import FlightControl
from sim_vehicle.params import ParamTable
from sim_vehicle.personality import personality
from sim_vehicle import backend, inner
from sim_vehicle.missions import MissionServer
from sim_vehicle.services import Services
from sim_vehicle.streams import default_rates
from sim_vehicle.telemetry import DEFAULT_HZ, FRAME, Streams, Telemetry

POLL_BUDGET_S = 0.002         # at most this long handling input before physics/telemetry get their turn
POLL_CHUNK = 32               # datagrams per link per round
RADIO_STATUS_ID = ml.MAVLINK_MSG_ID_RADIO_STATUS


class Vehicle(Reporting):
    def __init__(self, cfg: Config):
        from quadlink.core.params import load_gains
        self.cfg = cfg
        self.pers = personality(cfg.autopilot)
        self.sysid = cfg.sysid
        physics_hz = backend.physics_hz(cfg)
        self.step_us = int(round(1e6 / physics_hz))
        self.period_steps = max(1, int(round(physics_hz / cfg.rate_hz)))
        self.period_us = self.period_steps * self.step_us
        self.rate_hz = 1e6 / self.period_us          # the rate actually run: a whole number of physics steps
        self.home = cfg.home if cfg.home is not None else self.pers.home
        self.t_us = 0
        af = cfg.airframe or backend.default_airframe(cfg)
        self.params = ParamTable(self.pers, af, cfg.gains or load_gains(), on_change=self._param_changed)
        self.params.values["sysid"] = float(cfg.sysid)
        self.physics = backend.make_physics(cfg, af, self.step_us * 1e-6)
        if hasattr(self.physics, "low_level_gains"):   # RotorPy: report its controllers' gains, not MC_* / ATC_*
            self.params.use_own_inner_loop(self.physics.low_level_gains())
        inner.attach(self)                        # PX4 / ArduPilot attitude+rate loops, allocator, motors
        self.battery = Battery(self.params["batt_mah"])
        self.fc = FlightControl(self)
        self.telemetry = Telemetry(self)
        self.commands = Commands(self)
        self.services = Services(self)
        self.missions = MissionServer(self)       # mission / fence / rally storage (mission protocol)
        self.rejected_setpoints = 0
        self.ignored_messages = 0
        self.handler_errors = 0
        self.params_refused = 0                # PARAM_SETs answered with the unchanged value (services.py)
        self.crashes = 0
        self.load_permille = 0
        self._log_times: dict = {}
        self._log_window = [0.0, 0, 0]         # window start, lines printed, lines suppressed
        self._st_second, self._st_count = -1, 0
        self._st_times: dict = {}
        self._pending_heartbeat = False
        self.stop_requested = False
        self._rx_seen: dict = {}
        self._tlog = TlogWriter(cfg.tlog, lambda: self.t_us) if cfg.tlog else None
        self._csv = open(cfg.log, "w") if cfg.log else None
        if self._csv:
            self._csv.write("t_us,mode,armed," + ",".join(f"x{i}" for i in range(12)) + ",w1,w2,w3,w4\n")
        self.links: list = []
        try:
            for url in cfg.outs:
                self.links.append(MavConnection(url, cfg.sysid, 1, tlog=self._tlog, tlog_rx=False,
                                                max_tcp_clients=cfg.max_tcp_clients))
                self.links[-1].light_decode = SETPOINT_LIGHT_DECODE   # setpoints as light messages (link/light.py)
        except Exception:
            self.close()
            raise
        self.signing = None
        if cfg.signing_key is not None:
            # one key, timestamp and replay table for all links (PX4 / ArduPilot): a signed packet captured on
            # one link is a replay on every other link too
            self.signing = SigningState(cfg.signing_key, cfg.signing_timestamp_file)
            for ln in self.links:
                ln.setup_signing(cfg.signing_key, cfg.signing_link_id, True,
                                 allow_unsigned=lambda mid: mid == RADIO_STATUS_ID, state=self.signing)
        # each personality's default stream rates; link 0 is PX4's onboard (offboard API) link (sim_vehicle.streams)
        self._streams = {id(ln): Streams(default_rates(self.pers, i)) for i, ln in enumerate(self.links)}
        self._name_by_id = {getattr(ml, "MAVLINK_MSG_ID_" + n): n for n in DEFAULT_HZ}
        c, s, ms = self.commands, self.services, self.missions
        self.handlers = {
            "COMMAND_LONG": lambda ln, m: c.handle(ln, m, False),
            "COMMAND_INT": lambda ln, m: c.handle(ln, m, True),
            "SET_MODE": c.handle_set_mode,
            "PARAM_REQUEST_LIST": s.param_request_list, "PARAM_REQUEST_READ": s.param_request_read,
            "PARAM_SET": s.param_set,
            "MISSION_REQUEST_LIST": ms.mission_request_list, "MISSION_COUNT": ms.mission_count,
            "MISSION_CLEAR_ALL": ms.mission_clear_all, "MISSION_ITEM_INT": ms.mission_item,
            "MISSION_ITEM": ms.mission_item, "MISSION_REQUEST_INT": ms.mission_request,
            "MISSION_REQUEST": ms.mission_request, "MISSION_ACK": ms.mission_ack,
            "TIMESYNC": s.timesync, "REQUEST_DATA_STREAM": s.request_data_stream,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint, "SET_ATTITUDE_TARGET": self._on_setpoint,
            "SET_ACTUATOR_CONTROL_TARGET": self._on_setpoint,
        }
        self.on_setpoint_message = None        # lockstep hook: called after each setpoint message for us
        self.setpoint_gate = None              # lockstep hook: gate(m) -> False drops the setpoint unhandled
        self.setpoint_link = None              # the link of the last setpoint for us

    # ------------------------------------------------------------------ helpers used by handlers
    def addressed_to_me(self, m, what: str) -> bool:
        ts, tc = getattr(m, "target_system", 0), getattr(m, "target_component", 0)
        if m.get_srcSystem() == self.sysid and m.get_srcComponent() == 1:
            self.count_ignored(f"{what} from our own system/component id")
            return False
        if ts not in (0, self.sysid):
            self.count_ignored(f"{m.get_type()} for system {ts}")
            return False
        if tc not in (0, 1):
            self.count_ignored(f"{m.get_type()} for component {tc}")
            return False
        return True

    def stream_name(self, msg_id: int):
        return self._name_by_id.get(msg_id)

    def streams_for(self, link) -> Streams:
        return self._streams[id(link)]

    def prearm_ok(self) -> bool:
        return self.battery.remaining_pct > 10.0

    def landed_state(self) -> int:
        fc, ph = self.fc, self.physics
        if ph.landed and not (fc.armed and fc.mode == "TAKEOFF"):
            return ml.MAV_LANDED_STATE_ON_GROUND
        if fc.mode == "TAKEOFF":
            return ml.MAV_LANDED_STATE_TAKEOFF
        if fc.mode == "LAND" or (fc.mode == "RTL" and fc.rtl_phase == "land"):
            return ml.MAV_LANDED_STATE_LANDING
        return ml.MAV_LANDED_STATE_IN_AIR

    def link_stats_total(self) -> int:
        return sum(ln.stats.rx_bad for ln in self.links)

    def on_mode_change(self, reason: str) -> None:
        self._pending_heartbeat = True
        cm = self.pers.custom_mode(self.fc.mode)
        if cm != getattr(self, "_reported_mode", None):      # ArduPilot's takeoff is inside GUIDED: no news
            self._reported_mode = cm
            self.statustext(6, f"Mode {self.pers.mode_label(self.fc.mode)}" + (f" ({reason})" if reason else ""))

    def on_arm_change(self, what: str) -> None:
        self._pending_heartbeat = True
        self.statustext(6, what.capitalize())

    def _param_changed(self, key: str, table: ParamTable) -> None:
        if key.startswith(("inner.", "airframe.")):
            inner.reconfigure(self)
        if key.startswith(("airframe.", "gains.")) or key in ("wind_n", "wind_e", "wind_d", "gust", "noise"):
            ph = self.physics
            if key.startswith("airframe."):
                ph.set_airframe(table.airframe)
            ph.wind_ned = (table["wind_n"], table["wind_e"], table["wind_d"])
            ph.gust_std = table["gust"]
            ph.noise = table["noise"]
            self.fc.rebuild()
        elif key == "sysid":
            self.sysid = int(table["sysid"])
            for ln in self.links:
                ln.source_system = self.sysid
            self._pending_heartbeat = True
        elif key == "batt_mah":
            self.battery.capacity_mah = table["batt_mah"]

    # ------------------------------------------------------------------ setpoints
    def _on_setpoint(self, link, m) -> None:
        if not self.addressed_to_me(m, "setpoint"):
            return
        self.setpoint_link = link              # lockstep: the link the frames' answers come on
        if self.setpoint_gate is not None and not self.setpoint_gate(m):
            return                     # lockstep: not an answer to the current frame (sim_vehicle/lockstep.py)
        tick = True
        try:
            tick = self._apply_setpoint(m)
        finally:
            if tick and self.on_setpoint_message is not None:
                self.on_setpoint_message()

    def _apply_setpoint(self, m) -> bool:
        """Handle one setpoint; False only if it was dropped because another sender is in control (such a
        setpoint does not advance the lockstep clock either)."""
        fc, p, pers = self.fc, self.params, self.pers
        src = (m.get_srcSystem(), m.get_srcComponent())
        # Takeover rule (docs/reliability.md): with --controller only that sender steers. Otherwise, while armed
        # (in any mode, not only OFFBOARD: an intruder streaming between ARM and the OFFBOARD switch must not
        # become the controller), the sender of the live stream keeps control until its stream has been lost
        # for COM_OF_LOSS_T.
        if self.cfg.controller is not None and src != self.cfg.controller:
            self.count_ignored(f"setpoint from {src[0]}/{src[1]}: not the configured controller")
            return False
        if (fc.armed and fc.controller_id not in (None, src) and src != self.cfg.controller
                and fc.offboard_stream_ok(self.t_us)):
            self.count_ignored(f"setpoint from {src[0]}/{src[1]}: {fc.controller_id} is in control")
            return False
        if pers.setpoint_modes is not None and fc.mode not in pers.setpoint_modes:
            self.count_ignored(f"{m.get_type()} outside {pers.mode_label(pers.setpoint_modes[0])}")
            return True
        t = m.get_type()
        try:
            if t == "SET_POSITION_TARGET_LOCAL_NED":
                if fc.mode in pers.attitude_only_modes:
                    raise spm.Rejected(f"{pers.mode_label(fc.mode)} accepts only SET_ATTITUDE_TARGET")
                sp = spm.position_target(m, self.physics.x, pers)
            else:                          # the outputs (quadlink.outputs): attitude, rates, actuator
                sp = spm.output_target(m, p.airframe, pers, pers.attitude_thrust_is_thrust(p), p["speed_up"],
                                       p["speed_dn"])
        except spm.Rejected as e:
            self.rejected_setpoints += 1
            self.log(f"setpoint rejected ({t}): {e} [total {self.rejected_setpoints}]", key="rej:" + str(e)[:20])
            return True
        sp.source = src
        fc.accept_setpoint(sp, self.t_us)
        if fc.mode in pers.target_ends_mode:
            fc.set_mode(pers.target_ends_mode[fc.mode], "new target")
        return True

    # ------------------------------------------------------------------ dispatch and time
    def dispatch(self, link, m) -> None:
        h = self.handlers.get(m._type)
        if h is None:
            return                     # heartbeats and everything we don't serve
        try:
            h(link, m)
            if self._pending_heartbeat:  # a commanded mode/arm change: show it at once (after the ACK)
                self.send_heartbeat()
        except Exception as e:         # never let one message take the vehicle down
            self.handler_errors += 1
            self.log(f"{m._type} handler error: {type(e).__name__}: {e} [total {self.handler_errors}]",
                     key="err:" + m._type)

    def poll_links(self, timeout_s: float) -> None:
        import select
        if timeout_s > 0:
            socks = self._wait_socks
            if socks is None:
                socks = [s for ln in self.links for s in ln.wait_sockets()]
                if all(ln.is_udp for ln in self.links):
                    self._wait_socks = socks       # UDP links: one socket each for their lifetime
            try:
                select.select(socks, (), (), timeout_s)
            except (OSError, ValueError):
                time.sleep(timeout_s)
        # Handle what has arrived, but for at most POLL_BUDGET_S of CPU: under a flood the rest stays queued in
        # the sockets (the kernel drops the excess) and physics, control and telemetry keep their schedule.
        tlog = self._tlog
        deadline = time.monotonic() + POLL_BUDGET_S
        busy = True
        chunk = self.poll_chunk
        while busy:
            busy = False
            for ln in self.links:
                msgs = ln.poll(0.0, chunk)
                n = ln.stats.rx_datagrams
                k = n - self._rx_seen.get(id(ln), 0)
                if k >= chunk or (k and not ln.is_udp):
                    busy = True          # more may be queued (a UDP poll short of a full chunk drained the socket)
                self._rx_seen[id(ln)] = n
                for m in msgs:
                    if tlog is not None:
                        ln.log_rx(m)     # logged as handled, so lockstep logs don't depend on batching
                    self.dispatch(ln, m)
                    if self.stop_requested:
                        return
                if self.step_done:
                    # lockstep: a setpoint advanced time and the next frame is out; its answer cannot be queued
                    # yet, so wait in select (which returns at once if anything is) instead of reading the socket
                    # to EAGAIN: one recvfrom and one exception fewer per step. Lockstep reads one datagram
                    # per poll (poll_chunk 1), so nothing read is left unhandled.
                    self.step_done = False
                    return
            if time.monotonic() >= deadline:
                return

    _wait_socks: list | None = None            # poll_links: the sockets of UDP-only links, built once
    poll_chunk = POLL_CHUNK                    # datagrams per link per round (sim_vehicle.lockstep: 1)
    step_done = False                          # set by sim_vehicle.lockstep after each lockstep step

    def advance_period(self) -> None:
        """One control tick, then `period_steps` physics steps; t_us advances by period_us."""
        fc, ph = self.fc, self.physics
        ph.set_rotor_command(fc.tick(self.t_us))
        self.battery.update(ph.thrust_N, ph.airframe.weight_N, fc.armed, self.period_us * 1e-6)
        if self._csv:
            x, w = ph.x, ph.w
            self._csv.write(f"{self.t_us},{fc.mode},{int(fc.armed)}," + ",".join(repr(v) for v in x) + ","
                            + ",".join(repr(v) for v in w) + "\n")
        step = ph.step
        for _ in range(self.period_steps):
            step()
        self.t_us += self.period_us
        if ph.crashed:
            ph.crashed = False
            self.crashes += 1
            fc.disarm("crash")
            self.statustext(2, "Crash: vehicle out of control, reset on the ground")

    def send_heartbeat(self) -> None:
        hb = self.telemetry.build("HEARTBEAT")
        for ln in self.links:
            ln.send(hb)
        self._pending_heartbeat = False

    def send_due(self, always=(), skip_due=(), only=None) -> None:
        """Send each link's due streams, then the `always` messages (in order), in one datagram per UDP link
        (MavConnection.begin_batch: one sendto and one wake-up of the controller per lockstep frame).
        only: the link that gets `always` (and skips `skip_due`); the others get their streams at their rates."""
        links = self.links
        for ln in links:
            ln.begin_batch()
        try:
            if self._pending_heartbeat:
                self.send_heartbeat()
            built: dict = {}                    # name -> (class, constructor arguments), built once for all links
            frame = None                        # the lockstep frame's payloads, built once for all links
            t = self.t_us
            fields = self.telemetry.fields
            for ln in links:
                mine = only is None or ln is only
                send = ln.send_args
                for name in self._streams[id(ln)].due(t, skip_due if mine else ()):
                    f = built.get(name) or built.setdefault(name, fields(name))
                    if f is not None:
                        send(*f)
                if not mine:
                    continue
                if always == FRAME and ln.packs_payloads():
                    # the lockstep frame: built and packed in one call each (the same bytes as below)
                    if frame is None:
                        frame = self.telemetry.frame_payloads()
                    ln.send_payloads(frame)
                    continue
                for name in always:
                    f = built.get(name) or built.setdefault(name, fields(name))
                    if f is not None:
                        send(*f)
        finally:
            for ln in links:
                ln.end_batch()

    def run_realtime(self) -> None:
        from sim_vehicle.realtime import run_realtime
        run_realtime(self)

    def close(self) -> None:
        self._wait_socks = None
        for ln in self.links:
            ln.close()
        if self._tlog:
            self._tlog.close()
        if self._csv:
            self._csv.close()
            self._csv = None

    def summary(self) -> str:
        st = [ln.stats for ln in self.links]
        return (f"t={self.t_us / 1e6:.3f} s, rx {sum(s.rx_packets for s in st)} ok / {sum(s.rx_bad for s in st)} bad "
                f"(crc {sum(s.rx_crc_errors for s in st)}, signature {sum(s.rx_sig_rejected for s in st)}), "
                f"setpoints rejected {self.rejected_setpoints}, ignored {self.ignored_messages}, "
                f"handler errors {self.handler_errors}, crashes {self.crashes}, "
                f"tcp clients dropped {sum(s.tcp_slow_dropped + s.tcp_silent_dropped for s in st)} "
                f"refused {sum(s.tcp_refused for s in st)}, "
                f"params refused {self.params_refused}")
