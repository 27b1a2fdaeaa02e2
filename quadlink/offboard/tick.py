"""The control tick of the flight's event loop: the controller run on one telemetry sample (propagated to when its
setpoint acts), the setpoint encoded for the output and sent, the per-tick log row. A mixin of EventLoop (loop.py),
which decides *when* a tick runs (frames in lockstep, the fixed-rate schedule otherwise); the phases and the log
row's columns live here because the row records them.
"""
from __future__ import annotations

import math

from quadlink.control.protocol import BodyWrench, Reference
from quadlink.core.mixer import mix
from quadlink.core.model import PSI, Z
from quadlink.core.state import VehicleState
from quadlink.offboard.lagpredict import record_accel
from quadlink.offboard.yaw import follow_heading, hold_heading, record_sent, target_offset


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


class ControlTick:
    """_control (the SMC cascade) and _control_protocol (any Controller): one tick each."""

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
            # a leg that started on the ground: level until airborne, references restart if it stays there (liftoff.py)
            level = self.liftoff.check(self, st, self.liftoff_z) if ref is None else False
            if self.freeze is not None and ref is None:      # setpoints safe to hold through a freeze
                self.freeze.apply(ctl)
            if hasattr(ctl, "filt_phi"):                     # the tilt filters turn with the heading (yaw.py)
                follow_heading(ctl, st[PSI])
                # no heading turn before lift-off (yaw.hold_heading; liftoff_z: loop._start_step)
                hold_heading(ctl, self.liftoff_z is not None and st[Z] < self.liftoff_z, st[PSI])
            if self.xy_pred is not None:                     # the x/y feedback's predicted state (lagpredict.py)
                self.xy_pred.observe(t_eff, st)
            phi_d, th_d, psi_d, u1 = ctl.update_position(st)
            u = ctl.update_attitude(st, 0.0, phi_d, th_d, psi_d, u1)   # the filter + eq (25) rates
            w = mix(u[0], u[1], u[2], u[3], self.coeffs)
            tm = self.tmap
            # an autopilot that divides the thrust by cos(lean) itself (ArduPilot ATC_ANGLE_BOOST) gets the
            # setpoint before that division (U1 of eq (41) already has it): its output stage then sees
            # setpoint(U1) (thrustmap.py: not linear in force on ArduPilot, so not setpoint(U1 cos) / cos)
            boost = max(math.cos(st[0]) * math.cos(st[2]), 0.1) if self.autopilot_boosts else 1.0
            fz_guard = self.freeze if ref is None else None
            obs = ctl.obs_tr if getattr(ctl, "observe", False) else None   # eso laws: thrust scale kappa_hat
            kap = obs.kappa if obs is not None else 1.0
            if out == "attitude":
                ar = ctl.attitude_ref
                tilt = (0.0, 0.0) if level else (ar[0], ar[1])
                if fz_guard is not None:                     # what is sent must be safe to hold (freeze.py)
                    ph_c, th_c, u1 = fz_guard.clamp_command(ctl, st, tilt[0], tilt[1], u1, scale=kap)
                    tilt = (ph_c, th_c)
            elif fz_guard is not None:
                u1 = fz_guard.clamp_command(ctl, st, st[0], st[2], u1, tilt=False, scale=kap)[2]
            u1_wire = tm.setpoint(u1) * boost / enc.inv_thrust_max if tm is not None else u1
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
                pc = inv.command(st, (0.0, 0.0, u[3]) if level else (u[1], u[2], u[3]))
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
                # no heading-turn term: the rates are body rates of a rigid body (a real vehicle), on which p = q = 0
                # already keeps the thrust direction world-fixed while the heading turns (adding r theta / -r phi,
                # right only on the paper plant's phi' = p kinematics, counted the turn twice; docs 11.12)
                ar = ctl.attitude_ref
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
                # ArduPilot integrates the yaw rate into its heading target and holds that: steer the target
                # (estimated, yaw.HeadingTarget), not the measured heading (dy = measured - target; 0 for PX4)
                dy = ky * target_offset(ctl, t_eff, st[PSI])
                if gt is None:
                    pc = (rc[0] + (ka - g.alpha_roll_1_s) * e[0],
                          rc[1] + (ka - g.alpha_pitch_1_s) * e[1],
                          rc[2] + (ky - g.alpha_yaw_1_s) * e[2] + dy)
                elif level:                                  # on the ground: steer its target level (liftoff.py)
                    pc = (-ka * gt[0], -ka * gt[1], rc[2] + (ky - g.alpha_yaw_1_s) * e[2] + dy)
                else:
                    pc = (rc[0] + ka * (ar[0] - gt[0]), rc[1] + ka * (ar[1] - gt[1]),
                          rc[2] + (ky - g.alpha_yaw_1_s) * e[2] + dy)
                    sb = list(st)
                    sb[0], sb[2] = gt
                if self.freeze is not None:                  # a held rate must not carry it off or tip it
                    fz = self.freeze
                    pq = fz.rate_bound_xy(pc[0], pc[1], sb, ctl.target, fz.xy_brake(ctl)) if ref is None else pc
                    pc = fz.rate_bound(pq[0], pq[1], sb[0], sb[2]) + (pc[2],)
                if gt is not None:
                    self.ground_tilt = (gt[0] + pc[0] * self.dt, gt[1] + pc[1] * self.dt)
                record_sent(ctl, pc, st[0], st[2])
                msg = enc.rates(t_ms, pc[0], pc[1], pc[2], u1_wire)
                sp = pc
            if tm is not None:
                u1_sent = tm.force(enc.thrust / boost)      # the U1 [N] the setpoint as sent stands for
                self.predictor.record(t_eff, sp, u1_sent)
                if self.xy_pred is not None:                 # the command's acceleration, + the disturbance estimate
                    record_accel(self.xy_pred, t_eff, ctl, st, u1_sent * kap / self.airframe.mass_kg, obs, level)
                if self.hover_est is not None:
                    self.hover_est.command(enc.thrust / boost)      # what the output stage sees after the boost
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
