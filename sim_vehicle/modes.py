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
from quadlink.control.protocol import BodyWrench, Reference, ThrustAttitude, ThrustRates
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
        idle = (getattr(getattr(ph, "inner", None), "idle_rotor_speed_rad_s", None)   # ArduPilot: MOT_SPIN_ARM
                or IDLE_FRACTION * v.params.airframe.omega_hover_rad_s)
        mode = self.mode
        # landed logic
        if ph.landed and self._wants_ground(mode):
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
        u = self._control(mode, x, t_us)
        if not isinstance(u, (BodyWrench, ThrustAttitude, ThrustRates)):
            u = BodyWrench(u[0], (u[1], u[2], u[3]))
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

    def _start(self, key, x, target, yaw):
        """Restart the controller at the current state when what it tracks changes."""
        ref = Reference((target[0], target[1], target[2]), yaw_rad=yaw)
        if self._active != key:
            self._active = key
            self.ctl.reset(VehicleState.from_model(x, self._t_s), ref)
            if self.smc is not self.ctl:               # the SMC stages (level / climb-rate paths) restart too
                self.smc.start(x, target, yaw)
            self._target = list(target)
            self._yaw = yaw
        self._ref = ref

    def _aim(self, x, y, z, yaw):
        """A new target for the running controller (no restart)."""
        self._ref = Reference((x, y, z), yaw_rad=yaw)

    def _fly(self, x, om):
        """One tick of the position controller through the Controller protocol -> BodyWrench."""
        return self.ctl.update(VehicleState.from_model(x, self._t_s, om), self._ref, self._t_s)

    def _hold_here(self, key, x):
        if self.reposition is not None:              # MAV_CMD_DO_REPOSITION: hold there instead
            tgt, yaw = self.reposition
            self.reposition = None
            self._active = None
            self._start(key, x, tgt, x[4] if yaw is None else yaw)
        elif self._active != key:
            self._start(key, x, (x[8], x[10], x[6]), x[4])
        else:
            self._aim(*self._target, self._yaw)

    def _control(self, mode, x, t_us):
        om = self.v.physics.omega_rel
        v = self.v
        if mode == "TAKEOFF":
            if self._active != "takeoff":
                self._start("takeoff", x, (x[8], x[10], self.takeoff_alt), x[4])
            if abs(x[6] - self.takeoff_alt) < 0.15 and abs(x[7]) < 0.25:
                v.statustext(6, "Takeoff complete")
                self.set_mode(v.pers.after_takeoff_mode, "takeoff complete")
                self._start("hold", x, (x[8], x[10], self.takeoff_alt), x[4])
            return self._fly(x, om)
        if mode == "LAND":
            if self._active != "land":
                self._start("land", x, (x[8], x[10], x[6]), x[4])
            self._descend(x)
            return self._fly(x, om)
        if mode == "RTL":
            return self._rtl(x, om)
        if mode in OFFBOARD_MODES:
            return self._offboard(x, om, t_us)
        self._hold_here("hold", x)
        return self._fly(x, om)

    def _descend(self, x):
        tz = max(self._target[2] - self.v.params["land_speed"] * self.dt, -1.0)
        if tz > x[6] + 1.0:      # don't let the target run away above a vehicle that sinks faster
            tz = x[6] + 1.0
        self._target[2] = tz
        self._aim(self._target[0], self._target[1], tz, self._yaw)

    def _rtl(self, x, om):
        alt = max(self.v.params["rtl_alt"], 1.0)
        if self.rtl_phase == "climb":
            if self._active != "rtl_climb":
                self._start("rtl_climb", x, (x[8], x[10], max(x[6], alt)), x[4])
            if abs(x[6] - self._target[2]) < 0.3:
                self.rtl_phase = "return"
        if self.rtl_phase == "return":
            if self._active != "rtl_return":
                self._start("rtl_return", x, (0.0, 0.0, max(x[6], alt)), x[4])
            if math.hypot(x[8], x[10]) < 0.3 and math.hypot(x[9], x[11]) < 0.3:
                self.rtl_phase = "land"
                self.v.statustext(6, "RTL: landing at home")
        if self.rtl_phase == "land":
            if self._active != "rtl_land":
                self._start("rtl_land", x, (0.0, 0.0, x[6]), x[4])
            self._descend(x)
        return self._fly(x, om)

    def _offboard(self, x, om, t_us):
        ctl, sp = self.smc, self.setpoint             # ctl: the SMC stages for attitude / rate / climb setpoints
        if sp is None:
            self._hold_here("hold", x)
            return self._fly(x, om)
        if self.guided_timed_out:                    # ArduPilot GUID_TIMEOUT: level, hold altitude
            if self._active != "level":
                self._start("level", x, (x[8], x[10], x[6]), x[4])
            _phi, _th, _psi, u1 = ctl.update_position(x)
            return ctl.update_attitude(x, om, 0.0, 0.0, self._yaw, u1)
        kind = sp.kind
        if kind == "position":
            yaw = self._yaw_from(sp, x)
            self._start("pos", x, sp.pos, yaw)
            return self._fly(x, om)
        if kind == "velocity":
            if self._active != "vel":
                self._start("vel", x, (x[8], x[10], x[6]), x[4])
            dt = self.dt
            t = self._target
            t[0] += sp.vel[0] * dt
            t[1] += sp.vel[1] * dt
            t[2] += sp.vel[2] * dt
            # keep the carrot within 2 m of the vehicle so a blocked climb (ground) cannot wind up
            for i, k in ((0, 8), (1, 10), (2, 6)):
                t[i] = min(max(t[i], x[k] - 2.0), x[k] + 2.0)
            self._yaw = self._yaw_from(sp, x)
            self._aim(t[0], t[1], t[2], self._yaw)
            return self._fly(x, om)
        if kind == "actuator":
            self._active = None
            return sp.u
        if sp.climb_rate is not None:                # ArduPilot: thrust as climb rate
            if self._active != "climb":
                self._start("climb", x, (x[8], x[10], x[6]), x[4])
            self._target[2] = min(max(self._target[2] + sp.climb_rate * self.dt, x[6] - 2.0), x[6] + 2.0)
            ctl.set_target(x[8], x[10], self._target[2], x[4])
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

    def _yaw_from(self, sp, x):
        if sp.yaw is not None:
            return sp.yaw
        if sp.yaw_rate is not None:
            self._yaw = self._yaw + sp.yaw_rate * self.dt
            return self._yaw
        return self._yaw if self._active else x[4]

    # ------------------------------------------------------------------ failsafes
    def _failsafes(self, t_us):
        v = self.v
        if self.mode == "OFFBOARD" and self.armed and not self.offboard_stream_ok(t_us):
            act = int(v.params["obl_act"])
            self.failsafe = True
            v.statustext(4, f"Failsafe: offboard setpoints lost for > {v.params['of_loss_t']:g} s")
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
