"""The flight's legs: what `quadlink fly` and the Python API fly between take-off and landing.

A leg is a goto (an absolute paper-frame target, a heading, a hold) or a trajectory (quadlink.paths, followed
with its velocity and acceleration as feed-forward); `plan_legs` builds them from the config's target,
waypoint file, QGroundControl plan, downloaded mission or trajectory. Each leg records its own metrics
(`_leg_record`). A mixin of `Flight` (flight.py), which owns the state machine and the event loop.
"""
from __future__ import annotations

import math

from quadlink.control.protocol import Reference
from quadlink.core.frames import ned_from_paper, paper_from_ned, yaw_paper_from_ned
from quadlink.link import mavlink
from quadlink.core.model import X, Y, Z
from quadlink.offboard.loop import LOG_COLUMNS, NCOL, PHASE_CODE, PHASES, PREARM_PHASES, EventLoop, restart  # noqa: F401  (LOG_COLUMNS, PHASE_CODE re-exported)
from quadlink.offboard.safety import FlightAbort
from quadlink.sim.monitor import EXIT_REFUSED


class LegsMixin:
    """Leg planning and flying for Flight (uses its event loop, telemetry and controller)."""

    def plan_legs(self) -> list:
        """The flight's legs from the config: ("goto", absolute paper target, yaw [rad] | None, hold [s]) and
        ("follow", trajectory, label). Waypoints and trajectories are NED relative to the start (quadlink.paths);
        needs start_xyz (connect_phase)."""
        cfg = self.cfg
        legs: list = []
        if self.waypoints:
            down = 0.0
            for wp in self.waypoints:
                yaw = None if wp.yaw_deg is None else yaw_paper_from_ned(math.radians(wp.yaw_deg))
                if wp.land:          # NAV_LAND: over its point at the last altitude; the autopilot lands there
                    if legs and (wp.north_m, wp.east_m) != tuple(ned_from_paper(legs[-1][1])[:2]):
                        legs.append(("goto", self.absolute_from_ned((wp.north_m, wp.east_m, down)), yaw, 0.0))
                    break
                legs.append(("goto", self.absolute_from_ned(wp.ned_m), yaw, wp.hold_s))
                down = wp.down_m
            if legs:
                legs[-1] = legs[-1][:3] + (max(legs[-1][3], cfg.hold_s),)
        if cfg.trajectory is not None:
            legs.append(("follow", cfg.trajectory, cfg.trajectory_label or "trajectory"))
        if not legs:
            tgt = tuple(self.start_xyz[i] + cfg.target[i] for i in range(3))
            legs.append(("goto", tgt, cfg.yaw_rad, cfg.hold_s))
        return legs

    def vehicle_mission(self) -> tuple:
        """Download the autopilot's mission (mission protocol, quadlink.offboard.mission) and its home
        (HOME_POSITION) -> waypoints relative to where the vehicle is now. Before streaming: blocking is fine."""
        from quadlink.offboard import mission
        from quadlink.paths import PathError, waypoints_from_mission
        v = self.vehicle
        try:
            items = mission.download(self.conn, v.system, v.component)
        except mission.MissionError as e:
            raise FlightAbort(f"--mission vehicle: {e}", code=EXIT_REFUSED, land=False) from None
        if v.profile.mission_home_at_seq0 and items and items[0].seq == 0:
            items = items[1:]               # ArduPilot keeps home as item 0 (AP_Mission): not a waypoint
        if not items:
            raise FlightAbort("--mission vehicle: the vehicle has no mission (upload one with a ground station)",
                              code=EXIT_REFUSED, land=False)
        home = None
        for _ in range(3):
            self.conn.send(self.conn.mav.command_long_encode(v.system, v.component, mavlink.MAV_CMD_REQUEST_MESSAGE,
                                                             0, mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0,
                                                             0))
            home = self.conn.wait_message("HOME_POSITION", 1.0, lambda m: m.get_srcSystem() == v.system)
            if home is not None:
                break
        if home is None:
            raise FlightAbort("--mission vehicle: no HOME_POSITION from the vehicle (needed to place global "
                              "waypoints)", code=EXIT_REFUSED, land=False)
        start_ned = ned_from_paper(self.start_xyz)
        rel = (start_ned[0] - home.x, start_ned[1] - home.y, start_ned[2] - home.z)
        try:
            wps = waypoints_from_mission(items, (home.latitude / 1e7, home.longitude / 1e7, home.altitude / 1e3),
                                         rel, source="vehicle mission")
        except PathError as e:
            raise FlightAbort(str(e), code=EXIT_REFUSED, land=False) from None
        self._stale_from = self.clock()      # the download held the loop: staleness counts from now
        self.say(f"mission: {len(items)} items downloaded -> {len(wps)} waypoints (home "
                 f"{home.latitude / 1e7:.7f}, {home.longitude / 1e7:.7f}, {home.altitude / 1e3:.2f} m)")
        return tuple(wps)

    def absolute_from_ned(self, ned_rel_m) -> tuple:
        """NED metres relative to the start -> the absolute paper-frame point (quadlink.core.frames)."""
        p = paper_from_ned(tuple(float(v) for v in ned_rel_m))
        return tuple(self.start_xyz[i] + p[i] for i in range(3))

    def from_origin(self, origin_abs, ned_rel_m) -> tuple:
        """NED metres relative to the absolute paper-frame point origin_abs -> absolute paper frame."""
        p = paper_from_ned(tuple(float(v) for v in ned_rel_m))
        return tuple(origin_abs[i] + p[i] for i in range(3))

    def _path_extent(self, legs) -> list:
        """Points of every trajectory leg the fence must admit (sampled every 0.1 s of its duration); a
        trajectory starts where the leg before it ended (or at the start)."""
        pts, origin = [], self.start_xyz
        for leg in legs:
            if leg[0] == "follow":
                tr = leg[1]
                n = max(2, int(tr.duration_s / 0.1))
                pts += [self.from_origin(origin, tr.sample(tr.duration_s * k / n).pos_ned_m) for k in range(n + 1)]
                origin = pts[-1]
            else:
                origin = leg[1]
        return pts

    def _leg_record(self, kind: str, label: str, target_abs) -> dict:
        rec = {"leg": len(self.legs) + 1, "kind": kind, "label": label,
               "target_ned_m": [round(a, 4) + 0.0 for a in ned_from_paper(
                   tuple(target_abs[i] - self.start_xyz[i] for i in range(3)))],
               "t_start_s": None, "time_to_arrive_s": None, "hold_s": 0.0}
        self.legs.append(rec)
        return rec

    def fly_to(self, tgt, yaw_rad=None, hold_s: float = 0.0, label: str = "") -> dict:
        """step -> hold: fly to the absolute paper-frame target (the controller restarts at the state of the
        next sample, which is also t = 0 of the step response, as in quadlink.sim.closedloop), within
        cfg.arrive_tol_m, then hold hold_s of vehicle time. Returns the leg's metrics."""
        cfg, tel = self.cfg, self.tel
        rec = self._leg_record("goto", label, tgt)
        leg_start = (tel.state[X], tel.state[Y], tel.state[Z])
        self.target_abs = tuple(tgt)
        self.div_ref = (leg_start, self.target_abs)
        self.yaw_ref = yaw_rad
        self.ctl_track_off()
        self.arrived_t = None
        self.step_t0 = None
        self.goto("step", (f"{label}: " if label else "") + f"to {tuple(round(a, 3) for a in tgt)} (paper frame; "
                  f"NED {tuple(round(v, 3) + 0.0 for v in ned_from_paper(tgt))})")
        self._pending_step = tgt
        self._spin(lambda: self.step_t0 is not None, 5.0, "start the step")
        if self.first_step_t0 is None:
            self.first_step_t0 = self.step_t0
        rec["t_start_s"] = round(self.step_t0, 4)
        self._spin(self._arrived, cfg.step_timeout_s, "reach the target", vehicle_time=True)
        t_arr = tel.t_s
        rec["time_to_arrive_s"] = round(t_arr - self.step_t0, 4)
        min_end = self.first_step_t0 + cfg.min_step_s
        t_end = max(t_arr + hold_s, min_end)
        self.goto("hold", f"within {cfg.arrive_tol_m:g} m after {t_arr - self.step_t0:.2f} s; hold "
                          f"{t_end - t_arr:.3g} s")
        self.arrived_t = t_arr
        self._spin(lambda: tel.t_s >= t_end, (t_end - tel.t_s) + 30.0, "hold", vehicle_time=True)
        rec["hold_s"] = round(tel.t_s - t_arr, 4)
        return rec

    def follow(self, traj, label: str = "trajectory", hold_s: float | None = None) -> dict:
        """step (following) -> hold: fly an analytic trajectory (quadlink.paths: NED relative to the start,
        position, velocity and acceleration) fed to the controller unshaped every tick, its derivatives as
        feed-forward; then hold at its end. Returns the leg's metrics with the tracking RMS error."""
        cfg, tel = self.cfg, self.tel
        # the path starts where the last leg ended (its target), or at the start position
        origin = self.target_abs if self.legs and self.target_abs is not None else self.start_xyz
        self._traj_origin = origin
        end = self.from_origin(origin, traj.sample(traj.duration_s).pos_ned_m)
        rec = self._leg_record("follow", label, end)
        n = 32
        pts = [self.from_origin(origin, traj.sample(traj.duration_s * k / n).pos_ned_m) for k in range(n)]
        centre = tuple(sum(p[i] for p in pts) / n for i in range(3))
        self.div_ref = ((tel.state[X], tel.state[Y], tel.state[Z]), centre)
        self.target_abs = end
        self.yaw_ref = yaw_paper_from_ned(traj.yaw_rad)
        self.arrived_t = None
        self.step_t0 = None
        self._track_err = [0.0, 0, 0.0]                    # sum of squares, samples, max [m]
        self.goto("step", f"follow {label} for {traj.duration_s:.2f} s (unshaped reference + feed-forward)")
        self._pending_step = self.from_origin(origin, traj.sample(0.0).pos_ned_m)
        self._spin(lambda: self.step_t0 is not None, 5.0, "start the trajectory")
        if self.first_step_t0 is None:
            self.first_step_t0 = self.step_t0
        t0 = self.step_t0
        rec["t_start_s"] = round(t0, 4)
        self._traj = (traj, t0)
        self._spin(lambda: tel.t_s - t0 >= traj.duration_s, traj.duration_s + cfg.step_timeout_s,
                   f"follow {label}", vehicle_time=True)
        self._traj = None
        self.ctl_track_off()
        self.yaw_ref = yaw_paper_from_ned(traj.yaw_rad)
        se, k, emax = self._track_err
        rec["tracking_rms_m"] = round(math.sqrt(se / k), 4) if k else None
        rec["max_error_m"] = round(emax, 4)
        rec["samples"] = k
        rec["duration_s"] = round(traj.duration_s, 4)
        hold = cfg.hold_s if hold_s is None else hold_s
        # the end of the path is a point at rest: hold there, shaped reference from where the vehicle is
        self._pending_step = end
        self._spin(lambda: self._pending_step is None, 5.0, "hold at the end of the trajectory")
        t_arr = tel.t_s
        self.goto("hold", f"{label} done, tracking RMS {rec['tracking_rms_m']} m; hold {hold:.3g} s")
        self.arrived_t = t_arr
        self._spin(lambda: tel.t_s >= t_arr + hold, hold + 30.0, "hold", vehicle_time=True)
        rec["hold_s"] = round(tel.t_s - t_arr, 4)
        return rec

    def ctl_track_off(self) -> None:
        self._traj = None
        if hasattr(self.ctl, "track"):
            self.ctl.track = None

    def path_reference(self, t_eff: float):
        """The trajectory's Reference at vehicle time t_eff (None outside a follow leg), paper frame, unshaped;
        also accumulates the tracking error of the measured sample against the reference of its own time."""
        if self._traj is None:
            return None
        traj, t0 = self._traj
        p = traj.sample(t_eff - t0)
        # attitude output: the acceleration acts through the tilt, which the autopilot's attitude loop reaches
        # ~reference_lag_s later (offboard/inner.py): feed it forward that much early (bundled PX4, 2 m circle in
        # 8 s: tracking RMS 0.075 -> 0.006 m). Not for rates: there quadlink closes the attitude loop itself and
        # the same lead made it worse (circle 0.025 -> 0.088 m; docs/api.md)
        lead = self.reference_lag_s if self.cfg.output == "attitude" else 0.0  # type: ignore[attr-defined]
        pa = traj.sample(t_eff - t0 + lead) if lead > 0 else p
        o = self._traj_origin
        ref = Reference(self.from_origin(o, p.pos_ned_m), yaw_rad=yaw_paper_from_ned(p.yaw_rad),
                        velocity_m_s=paper_from_ned(p.vel_ned_m_s), acceleration_m_s2=paper_from_ned(pa.acc_ned_m_s2),
                        shaped=False)
        st, ts = self.tel.state, self.tel.t_s
        if ts >= t0:
            pm = self.from_origin(o, traj.sample(ts - t0).pos_ned_m)
            e2 = (st[X] - pm[0]) ** 2 + (st[Y] - pm[1]) ** 2 + (st[Z] - pm[2]) ** 2
            acc = self._track_err
            acc[0] += e2
            acc[1] += 1
            acc[2] = max(acc[2], math.sqrt(e2))
        return ref

    def _arrived(self) -> bool:
        st, tgt = self.tel.state, self.target_abs
        d = math.sqrt((st[X] - tgt[0]) ** 2 + (st[Y] - tgt[1]) ** 2 + (st[Z] - tgt[2]) ** 2)
        return d <= self.cfg.arrive_tol_m
