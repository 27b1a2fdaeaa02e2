"""Onboard flight modes and failsafes. Control goes through a quadlink.control Controller + the mixer.

The position modes (TAKEOFF, HOLD-like, LAND, RTL, OFFBOARD position/velocity) fly the configured position
controller (`sim-vehicle --position-controller smc|pid`, built by quadlink.control.make_controller) through the
Controller protocol, one `update(VehicleState, Reference, t)` per tick, then quadlink.sim.loop.allocate (the
mixer) -- the same step as the offline loop. Attitude, rate and climb-rate setpoints are tracked with the
paper's attitude SMC stages (update_attitude / update_rates / update_position): the vehicle's inner loops.

One `tick(t_us)` per control period (1/rate_hz) turns the current mode and setpoint into rotor speeds:

    mode              what the SMC is asked to do
    disarmed          rotors stopped
    armed, landed     rotors at idle (no takeoff requested); auto-disarm after disarm_prflt (COM_DISARM_PRFLT /
                      DISARM_DELAY) if it never left the ground, or disarm_land (COM_DISARM_LAND) after a landing
    TAKEOFF           climb to the takeoff altitude above the arming point; then PX4 -> HOLD, ArduPilot -> GUIDED
    HOLD-like         hold the position where the mode was entered (HOLD, POSCTL, ALTCTL, ALT_HOLD, POSHOLD,
                      BRAKE, IDLE in the air: there is no pilot input, so every manual mode holds)
    LAND              descend at land_speed above the entry point; touchdown -> rotors idle -> disarm
    RTL               climb to rtl_alt (if lower), fly home, then land
    OFFBOARD/GUIDED   follow the last valid setpoint (position, velocity [integrated into a moving position
                      target], attitude+thrust, attitude+climb rate, body rates+thrust, actuator controls)
Failsafes (sim time):
    PX4 OFFBOARD: no valid setpoint for COM_OF_LOSS_T -> COM_OBL_RC_ACT (0,1,2,5 HOLD; 3 RTL; 4 LAND; 6,7 disarm)
    ArduPilot GUIDED(_NOGPS): attitude/rate/actuator/velocity target older than GUID_TIMEOUT -> level
    (roll = pitch = 0, yaw kept) and hold altitude; position targets never time out (AP-GUIDED).
"""
from __future__ import annotations

import math

from quadlink.control import make_controller
from quadlink.control.controller import SMCController
from quadlink.control.protocol import BodyWrench, Reference, ThrustAttitude, ThrustRates, wrench
from quadlink.core.state import VehicleState
from quadlink.sim.loop import allocate

HOLD_LIKE = ("HOLD", "POSHOLD", "BRAKE", "ALT_HOLD", "POSCTL", "ALTCTL", "IDLE")
OFFBOARD_MODES = ("OFFBOARD", "GUIDED", "GUIDED_NOGPS")
IDLE_FRACTION = 0.2          # armed-idle rotor speed as a fraction of the hover speed


class FlightControl:
    def __init__(self, vehicle):
        self.v = vehicle                        # sim_vehicle.vehicle.Vehicle (physics, params, events)
        self.rate_hz = vehicle.rate_hz
        self.dt = 1.0 / self.rate_hz
        self.mode = vehicle.pers.boot_mode
        self.armed = False
        self.failsafe = False
        self.setpoint = None                    # last valid Setpoint
        self.setpoint_t_us = -10**12            # time of the last valid setpoint
        self.controller_id = None               # (sysid, compid) streaming setpoints
        self.arm_t_us = 0
        self.left_ground = False
        self.touchdown_t_us = None
        self.takeoff_alt = 2.5
        self.rtl_phase = None
        self.guided_timed_out = False
        self.reposition = None                  # ((x, y, z) paper, yaw or None): next hold target
        self._active = None                     # what the SMC is currently tracking (for resets)
        self._target = [0.0, 0.0, 0.0]
        self._yaw = 0.0
        self._ref = Reference((0.0, 0.0, 0.0))  # what the position controller is asked to reach
        self._t_s = 0.0
        self.rebuild()

    def rebuild(self):
        """(Re)create the controllers from the current airframe/gains (after a PARAM_SET); restart in place."""
        v = self.v
        af = v.params.airframe
        self.smc = SMCController(af, v.params.gains, rate_hz=self.rate_hz)   # attitude/rate setpoint tracking
        name = getattr(v.cfg, "position_controller", "smc")
        self.ctl = self.smc if name == "smc" else make_controller(name, af, None, self.rate_hz)
        self.c = v.physics.c
        self._active = None

    # ------------------------------------------------------------------ transitions
    def set_mode(self, mode: str, reason: str = "") -> None:
        if mode == self.mode:
            return
        self.mode = mode
        self._active = None
        self.rtl_phase = "climb" if mode == "RTL" else None
        self.guided_timed_out = False
        self.v.on_mode_change(reason)

    def arm(self, t_us: int) -> None:
        self.armed = True
        self.arm_t_us = t_us
        self.left_ground = False
        self.touchdown_t_us = None
        self._active = None
        self.v.on_arm_change("armed")

    def disarm(self, reason: str) -> None:
        if not self.armed:
            return
        self.armed = False
        self._active = None
        if self.mode == "TAKEOFF":
            self.mode = self.v.pers.after_takeoff_mode
        self.v.on_arm_change(f"disarmed ({reason})" if reason else "disarmed")

    def offboard_stream_ok(self, t_us: int) -> bool:
        loss = max(self.v.params["of_loss_t"], 0.05)
        return self.setpoint is not None and t_us - self.setpoint_t_us <= loss * 1e6

    def accept_setpoint(self, sp, t_us: int) -> None:
        sp.t_us = t_us
        self.setpoint = sp
        self.setpoint_t_us = t_us
        self.controller_id = sp.source
        self.guided_timed_out = False

    # ------------------------------------------------------------------ control tick
    def tick(self, t_us: int):
        """One control period: mode logic, failsafes, SMC, mixer -> rotor speed command [rad/s] x4."""
        v, ph = self.v, self.v.physics
        x = ph.x
        self._failsafes(t_us)
        if not self.armed:
            self.left_ground = False
            return (0.0, 0.0, 0.0, 0.0)
        if not ph.on_ground:
            self.left_ground = True
            self.touchdown_t_us = None
        mode = self.mode
        # landed logic
        if ph.landed and self._wants_ground(mode):
            idle = (getattr(getattr(ph, "inner", None), "idle_rotor_speed_rad_s", None)   # ArduPilot: MOT_SPIN_ARM
                    or IDLE_FRACTION * v.params.airframe.omega_hover_rad_s)
            if self.left_ground or mode in ("LAND", "RTL"):
                if self.touchdown_t_us is None:
                    self.touchdown_t_us = t_us
                    v.statustext(6, "Landing detected")
                delay = v.pers.landed_disarm_delay_s(v.params)
                if (t_us - self.touchdown_t_us) >= delay * 1e6:
                    self.disarm("landed")
                    return (0.0,) * 4
            else:
                dp = v.params["disarm_prflt"]
                if dp > 0 and (t_us - self.arm_t_us) >= dp * 1e6:
                    self.disarm("no takeoff within %g s" % dp)
                    return (0.0,) * 4
            self._active = None
            return (idle,) * 4
        self._t_s = t_us * 1e-6
        u = self._control(mode, VehicleState.from_model(x, self._t_s, ph.omega_rel), t_us)
        if not isinstance(u, (BodyWrench, ThrustAttitude, ThrustRates)):
            u = wrench(u[0], (u[1], u[2], u[3]))
        if v.physics.own_inner_loop:     # the backend allocates (sim_vehicle.backend): wrench, or its own inner loop
            return u
        return allocate(u, self.c)

    def _wants_ground(self, mode) -> bool:
        """True if the mode, with the vehicle landed, keeps it on the ground (no takeoff requested)."""
        if mode in ("LAND",) or mode in HOLD_LIKE:
            return True
        if mode == "RTL":
            return self.rtl_phase == "land" or not self.left_ground
        if mode == "TAKEOFF":
            return False
        if mode in OFFBOARD_MODES:
            sp = self.setpoint
            if sp is None or self.guided_timed_out:
                return True
            if sp.kind == "position":
                return sp.pos[2] <= 0.05
            if sp.kind == "velocity":
                return sp.vel[2] <= 0.0
            if sp.climb_rate is not None:
                return sp.climb_rate <= 0.0
            thrust = sp.thrust_N if sp.thrust_N is not None else sp.u[0]
            return thrust <= self.c.mass_kg * self.c.gravity_m_s2
        return True

    def _start(self, key, st, target, yaw):
        """Restart the controller at the current state `st` (VehicleState) when what it tracks changes."""
        ref = Reference((target[0], target[1], target[2]), yaw_rad=yaw)
        if self._active != key:
            self._active = key
            self.ctl.reset(st, ref)
            if self.smc is not self.ctl:               # the SMC stages (level / climb-rate paths) restart too
                self.smc.start(st.model_view(), target, yaw)
            self._target = list(target)
            self._yaw = yaw
        self._ref = ref

    def _aim(self, x, y, z, yaw):
        """A new target for the running controller (no restart)."""
        self._ref = Reference((x, y, z), yaw_rad=yaw)

    def _fly(self, st):
        """One tick of the position controller through the Controller protocol -> BodyWrench."""
        return self.ctl.update(st, self._ref, st.t_s)

    @staticmethod
    def _here(st):
        """The current position and heading (x, y, z), psi of a VehicleState."""
        return st.position_m, st.attitude_rad[2]

    def _hold_here(self, key, st):
        if self.reposition is not None:              # MAV_CMD_DO_REPOSITION: hold there instead
            tgt, yaw = self.reposition
            self.reposition = None
            self._active = None
            self._start(key, st, tgt, st.attitude_rad[2] if yaw is None else yaw)
        elif self._active != key:
            self._start(key, st, *self._here(st))
        else:
            self._aim(*self._target, self._yaw)

    def _control(self, mode, st, t_us):
        v = self.v
        (px, py, pz), psi = self._here(st)
        if mode == "TAKEOFF":
            if self._active != "takeoff":
                self._start("takeoff", st, (px, py, self.takeoff_alt), psi)
            if abs(pz - self.takeoff_alt) < 0.15 and abs(st.velocity_m_s[2]) < 0.25:
                v.statustext(6, "Takeoff complete")
                self.set_mode(v.pers.after_takeoff_mode, "takeoff complete")
                self._start("hold", st, (px, py, self.takeoff_alt), psi)
            return self._fly(st)
        if mode == "LAND":
            if self._active != "land":
                self._start("land", st, (px, py, pz), psi)
            self._descend(st)
            return self._fly(st)
        if mode == "RTL":
            return self._rtl(st)
        if mode in OFFBOARD_MODES:
            return self._offboard(st, t_us)
        self._hold_here("hold", st)
        return self._fly(st)

    def _descend(self, st):
        z = st.position_m[2]
        tz = max(self._target[2] - self.v.params["land_speed"] * self.dt, -1.0)
        if tz > z + 1.0:         # don't let the target run away above a vehicle that sinks faster
            tz = z + 1.0
        self._target[2] = tz
        self._aim(self._target[0], self._target[1], tz, self._yaw)

    def _rtl(self, st):
        alt = max(self.v.params["rtl_alt"], 1.0)
        (px, py, pz), psi = self._here(st)
        if self.rtl_phase == "climb":
            if self._active != "rtl_climb":
                self._start("rtl_climb", st, (px, py, max(pz, alt)), psi)
            if abs(pz - self._target[2]) < 0.3:
                self.rtl_phase = "return"
        if self.rtl_phase == "return":
            if self._active != "rtl_return":
                self._start("rtl_return", st, (0.0, 0.0, max(pz, alt)), psi)
            vel = st.velocity_m_s
            if math.hypot(px, py) < 0.3 and math.hypot(vel[0], vel[1]) < 0.3:
                self.rtl_phase = "land"
                self.v.statustext(6, "RTL: landing at home")
        if self.rtl_phase == "land":
            if self._active != "rtl_land":
                self._start("rtl_land", st, (0.0, 0.0, pz), psi)
            self._descend(st)
        return self._fly(st)

    def _offboard(self, st, t_us):
        ctl, sp = self.smc, self.setpoint             # ctl: the SMC stages for attitude / rate / climb setpoints
        x, om = st.model_view(), st.omega_rel_rad_s   # (the stages work on the model's list)
        pos, psi = self._here(st)
        if sp is None:
            self._hold_here("hold", st)
            return self._fly(st)
        if self.guided_timed_out:                    # ArduPilot GUID_TIMEOUT: level, hold altitude
            if self._active != "level":
                self._start("level", st, pos, psi)
            _phi, _th, _psi, u1 = ctl.update_position(x)
            return ctl.update_attitude(x, om, 0.0, 0.0, self._yaw, u1)
        kind = sp.kind
        if kind == "position":
            yaw = self._yaw_from(sp, st)
            self._start("pos", st, sp.pos, yaw)
            return self._fly(st)
        if kind == "velocity":
            if self._active != "vel":
                self._start("vel", st, pos, psi)
            dt = self.dt
            t = self._target
            for i in range(3):
                # integrate the velocity into the carrot, kept within 2 m of the vehicle so a blocked climb
                # (ground) cannot wind up
                t[i] = min(max(t[i] + sp.vel[i] * dt, pos[i] - 2.0), pos[i] + 2.0)
            self._yaw = self._yaw_from(sp, st)
            self._aim(t[0], t[1], t[2], self._yaw)
            return self._fly(st)
        if kind == "actuator":
            self._active = None
            return sp.u
        if sp.climb_rate is not None:                # ArduPilot: thrust as climb rate
            if self._active != "climb":
                self._start("climb", st, pos, psi)
            self._target[2] = min(max(self._target[2] + sp.climb_rate * self.dt, pos[2] - 2.0), pos[2] + 2.0)
            ctl.set_target(pos[0], pos[1], self._target[2], psi)
            _phi, _th, _psi, u1 = ctl.update_position(x)
        else:
            u1 = sp.thrust_N
            if self._active not in ("att", "rates"):
                ctl.start(x)
            self._active = "att" if kind == "attitude" else "rates"
        if self.v.physics.own_inner_loop:     # the backend's own attitude/rate controller tracks the setpoint
            return ThrustAttitude(u1, sp.att) if kind == "attitude" else ThrustRates(u1, sp.rates)
        if kind == "attitude":
            return ctl.update_attitude(x, om, sp.att[0], sp.att[1], sp.att[2], u1)
        return ctl.update_rates(x, om, sp.rates[0], sp.rates[1], sp.rates[2], u1)

    def _yaw_from(self, sp, st):
        if sp.yaw is not None:
            return sp.yaw
        if sp.yaw_rate is not None:
            self._yaw = self._yaw + sp.yaw_rate * self.dt
            return self._yaw
        return self._yaw if self._active else st.attitude_rad[2]

    # ------------------------------------------------------------------ failsafes
    def _failsafes(self, t_us):
        v = self.v
        if self.mode == "OFFBOARD" and self.armed and not self.offboard_stream_ok(t_us):
            act = int(v.params["obl_act"])
            self.failsafe = True
            v.statustext(4, f"Failsafe: offboard setpoints lost for > {v.params['of_loss_t']:g} s")
            gap_s = (t_us - self.setpoint_t_us) / 1e6 if self.setpoint is not None else float("nan")
            v.log(f"offboard loss: last setpoint {gap_s:.3f} s of vehicle time before the failsafe", key="of_loss")
            if act in (6, 7):
                self.disarm("offboard loss")
                self.set_mode("HOLD", "offboard loss")
            else:
                self.set_mode({3: "RTL", 4: "LAND"}.get(act, "HOLD"), "offboard loss")
        elif self.mode in ("GUIDED", "GUIDED_NOGPS") and self.setpoint is not None and not self.guided_timed_out:
            sp = self.setpoint
            if sp.kind != "position" and t_us - self.setpoint_t_us > v.params["guid_timeout"] * 1e6:
                self.guided_timed_out = True
                self._active = None
                v.statustext(4, f"Guided: target timed out after {v.params['guid_timeout']:g} s, holding altitude")
        if self.failsafe and (not self.armed or self.mode == "OFFBOARD"):
            self.failsafe = False
