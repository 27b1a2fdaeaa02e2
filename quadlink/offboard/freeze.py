"""Setpoints that are safe to hold through a freeze of quadlink, and the recovery after one (issue 14).

A real autopilot keeps flying the last attitude (or rate) setpoint and thrust it got until its offboard timeout
(PX4 `COM_OF_LOSS_T`, 1 s by default: mc_att_control tracks the last vehicle_attitude_setpoint; ArduPilot
`GUID_TIMEOUT`, 3 s: ModeGuided::angle_control_run keeps the last target, then levels). quadlink cannot act
while it is frozen (SIGSTOP, a swapped-out process), so whatever it sent last is flown for the whole freeze:
a 0.6 s freeze in the 6 m/s^2 climb of a 5 m step added 3.8 m/s and 3.3 m, and no braking from there stops
within 1 m of the target.

`FreezeGovernor` bounds the shaped reference so that at every tick the command it leads to can be held for
`hold_s` and then braked from:

* along the direction to the target (z, and the x/y plane as a vector), with d the distance left, v the speed
  toward the target and a the acceleration toward it, holding a for T = hold_s, reacting after L = lag_s and
  braking at b stops after  v T + a T^2/2 + (v + a T) L + (v + a T)^2 / (2 b);  that must be <= d + margin_m.
  The largest such a is the acceleration limit toward the target this tick (negative: the reference must
  already slow down); braking (the shaper's own curve) is never limited. The cost is a slower approach near
  the target (measured in docs/flying-real-vehicles.md section 11). A climb's braking *beyond* the plan's, which
  a freeze would hold into a fall below the target, is cut (offboard/heldbrake.py, fly's default).
* `recover()` after a stall: the controller restarts from the measured state (loop.py); if the measured
  speed cannot be braked with the reference's nominal deceleration before the target, the reference brakes
  with the physical envelope (`brake_boost`) until it can, instead of overshooting with its nominal curve.

Rates output: a held body-rate setpoint integrates into attitude (both autopilots, and ArduPilot's
input_quaternion also advances an attitude target by its rate feed-forward every loop), so `rate_bound`
clips each roll/pitch rate so that holding it for hold_s cannot tilt past `tilt_safe_rad`; those bounds are
offboard/heldrates.py (HeldRateBounds, mixed in).

The stop kinematics (accel_limit, speed_limit, held_rate_stop_m, the two-stage Braking) are offboard/braking.py;
the recovery's roll-forward of the references is offboard/preroll.py.
"""
from __future__ import annotations

import math

from quadlink.offboard.braking import (Braking, accel_limit, as_braking, held_rate_back_m, held_rate_side_max,  # noqa: F401 (re-exported)
                                       held_rate_stop_m, speed_limit, z_rest_after_s)
from quadlink.offboard.heldbrake import climb_brake_cut
from quadlink.offboard.heldrates import RATE_FLOOR_RAD_S, HeldRateBounds  # noqa: F401 (re-exported)
from quadlink.offboard.measuredstop import measured_xy_braking
from quadlink.offboard.pathsync import PLAN_TICKS_PER_TICK, PathSync
from quadlink.offboard.preroll import _stages, preroll

RESUME_LAG_Z_S = 0.1        # after a freeze the thrust acts at once (recover() puts the plan's braking in front)
RESUME_DETECT_S = 0.05      # a freeze is over a little after the autopilot's last setpoint was held hold_s
A_FLOOR_M_S2 = 0.3           # the shapers' acceleration limits never go below this ...
V_FLOOR_M_S = 0.3            # ... nor their speed limits
Z_REST_M_S = 0.05            # a recovery's vertical reference slower than this, moving away from its target, is at rest


class FreezeGovernor(HeldRateBounds):
    """Per-tick limits on an SMC cascade's shapers (shape_z: StepShaper, shape_xy: PlanarShaper, possibly
    wrapped by offboard/inner.py's LaggedReference, which passes attributes through)."""

    def __init__(self, ctl, *, hold_s: float, margin_m: float, lag_xy_s: float, tilt_max_rad: float,
                 tilt_safe_rad: float | None = None, brake_boost: float = 1.4, measured_stop: bool = False,
                 speed_bound: bool = False, climb_brake_cap: bool = False):
        if not (hold_s > 0 and math.isfinite(hold_s)):
            raise ValueError(f"hold_s must be a finite number > 0, got {hold_s!r}")
        if not (margin_m > 0 and math.isfinite(margin_m)):
            raise ValueError(f"margin_m must be a finite number > 0, got {margin_m!r}")
        if not isinstance(getattr(ctl, "output", None), str):
            # every real controller says what it sends (SMCController, PIDController: .output); the bounds differ per
            # output (the attitude output's x/y limit through v_max, the rates output's held-rate bounds)
            raise TypeError(f"the freeze guard needs a controller with an output ('attitude' or 'rates'), "
                            f"got {type(ctl).__name__} without one")
        self.hold_s, self.margin_m, self.lag_xy_s = hold_s, margin_m, lag_xy_s
        self.measured_stop = measured_stop              # the attitude output's x/y hold judged on the measured state
        self.speed_bound = speed_bound                  # rates: a held braking rate bounded by the speed it takes off
        self.climb_brake_cap = climb_brake_cap          # a climb's braking beyond the plan's cut to what may be held
        self.lag_z_s = RESUME_LAG_Z_S                   # heldbrake.py: the reaction after a resume
        self.n_speed_limited = 0                        # rates output: ticks whose braking rate heldspeed.py cut
        self.T = hold_s + RESUME_DETECT_S
        sz, sxy = ctl.shape_z, ctl.shape_xy
        self.z0 = (sz.a_max, sz.a_neg)                  # up, down acceleration limits as built
        self.xy0 = sxy.a_max
        self.vz0, self.vxy0 = sz.v_max, sxy.v_max
        self.accel_z_up0 = getattr(ctl, "accel_z_up", None)
        self.tilt_safe = tilt_safe_rad if tilt_safe_rad is not None else tilt_max_rad + math.radians(10.0)
        g = ctl.c.gravity_m_s2
        f_max = ctl.f_max
        # the physical envelope a recovery may brake with: z up-braking (a descent) f_max - g, down-braking
        # (a climb) g - 0.1 g (controller.py's floor on the vertical force); x/y the full tilt at hover
        self.z_phys = (max(f_max - g, self.z0[0]), 0.9 * g)
        self.xy_phys = g * math.tan(tilt_max_rad)
        self.boost = brake_boost
        self.recovering = False
        self.n_limited = 0                              # ticks where the hold limit was below the nominal one
        self.n_recover_ticks = 0
        self.n_rate_limited = 0                         # rates output: ticks whose toward-target rate was cut
        self.n_side_limited = 0                         # rates output: ticks whose rate across the path was cut
        self.n_cmd_limited = 0                          # ticks whose sent acceleration toward the target was cut
        self._z_rest_s = math.inf                       # apply(): when z is at rest at the latest after a freeze now
        self._z_after = (1.0, 0.0)                      # apply(): (sign, speed toward the z target after the hold)
        self._az_sent = 0.0                             # clamp_command(): vertical acceleration of the last setpoint
        self.lift_force_held = True                     # heldrates: a held rate (False: a held torque, RotorPy)
        self.climb_profile = None                       # heldbrake: the climb profile's a(v) (climbhold / climbtrust)
        self._leg_target, self._leg_xy = None, (0.0, 0.0)   # the leg's x/y target and start (_side_rate_bound)
        self._ctl = ctl                                 # heldrates._excess_rate_bound: its attitude_ref, f_max
        self.n_excess_limited = 0                       # rates output: ticks whose tilt beyond the asked one was cut
        self.planner = True                             # this governor generates the leg's plan path (its copies not)
        self._sync_leg: tuple | None = None             # the target whose plan path is `sync` (pathsync.py) ...
        self.sync: PathSync | None = None
        self.sync_on = False                            # ... after a freeze: on along it until the leg's end
        self.n_sync_ticks = 0                           # ticks after a freeze whose axis ahead of the path was capped

    # ------------------------------------------------------------------ per tick
    def apply(self, ctl) -> None:
        """Set this tick's shaper limits (call right before ctl.update_position)."""
        sz, sxy = ctl.shape_z, ctl.shape_xy
        tx, ty, tz = ctl.target
        if (tx, ty) != self._leg_target:                # a new leg: it starts where its reference does
            self._leg_target, self._leg_xy = (tx, ty), (sxy.rx, sxy.ry)
        if self.planner and ctl.target != self._sync_leg:
            self._new_leg(ctl)
        up0, dn0 = self.z0
        limited = False
        # --- z: toward-target acceleration (climb: a_max, descent: a_neg); the braking one stays
        d = tz - sz.r
        s = 1.0 if d >= 0.0 else -1.0
        v_t = s * sz.v
        brake = dn0 if s > 0 else up0
        if self.recovering:
            brake = min(brake * self.boost, self.z_phys[1] if s > 0 else self.z_phys[0])
        a = accel_limit(abs(d), v_t, self.T, RESUME_LAG_Z_S, brake, self.margin_m)
        toward0 = up0 if s > 0 else dn0
        # a negative limit (the reference must already slow down) only while the shaper's look-ahead is on this
        # side of the target: beyond it the shaper brakes with *this* limit, and a negative one would be a
        # braking curve of sqrt(negative) (math domain error); there the floor
        e_la = d - sz.v * sz.tau
        lo = -brake if (e_la >= 0.0) == (s > 0) and e_la != 0.0 else A_FLOOR_M_S2
        toward = max(min(a, toward0), lo)
        if self.recovering and v_t < 0.0:
            # a recovery whose reference passed its target (restarted too fast to stop before it): the acceleration
            # toward the target brakes that overshoot -- the hold limit of an approach is no bound on it (it fell to
            # 0.1 m/s^2: RotorPy rates (10, -10, -10), 0.6 s at 0.5, 4.5 m/s 0.6 m below the target at the resume, the
            # reference 0.97 m past it), the recovery's envelope is
            toward = min(toward0 * self.boost, self.z_phys[0] if s > 0 else self.z_phys[1])
        limited |= toward < toward0
        if s > 0:
            sz.a_max, sz.a_neg = toward, brake
        else:
            sz.a_max, sz.a_neg = brake, toward
        if self.accel_z_up0 is not None and getattr(ctl, "observe", False):
            ctl.accel_z_up = sz.a_max                   # the observer law re-caps shape_z.a_max with this
        # when the vertical reference is at rest at the latest if quadlink froze now (the x/y stop's first stage)
        smooth = getattr(sz, "smooth", None)
        delay = getattr(sz, "lag_s", 0.0) + (0.5 * smooth.n * sz.dt if smooth is not None else 0.0)
        # what a freeze now holds: the vertical acceleration last sent (clamp_command), at most the limit
        a_hold = min(s * self._az_sent, toward)
        self._z_rest_s = z_rest_after_s(abs(d), v_t, a_hold, self.T, brake, delay)
        self._z_after = (s, v_t + a_hold * self.T)     # speed toward the z target after a hold now
        # --- x/y as a vector: the planar shaper has one norm limit for accelerating and braking, so the hold
        # limit applies only while it is not braking on its own curve; a speed above what may be held at a = 0
        # is taken away through v_max
        ex, ey = tx - sxy.rx, ty - sxy.ry
        dist = math.hypot(ex, ey)
        a0 = self.xy0
        brk = self.xy_braking(ctl)                     # the stop after a freeze now
        b = self.xy_brake(ctl)                          # what the reference's own braking curve counts on
        if dist > 1e-6:
            v_t = (sxy.vx * ex + sxy.vy * ey) / dist
            a = accel_limit(dist, v_t, self.T, self.lag_xy_s, brk, self.margin_m)
            lin = b / (sxy.k * sxy.k)
            curve = sxy.k * dist if dist <= lin else math.sqrt(2.0 * b * (dist - 0.5 * lin))
            braking = v_t >= curve
            # a horizontal speed that may not be held is taken away through v_max (the planar shaper has no
            # negative limit to brake with): a < 0 is the deceleration that must already be under way for the
            # command a freeze now would hold (that deceleration: accel_limit counts it) to stop within the margin,
            # so the reference decelerates at a -- it reaches v + a tau after its velocity lag tau. The coast speed
            # (speed_limit, a = 0) is the floor. Before, the cap was that coast speed whenever a < 0, as if the held
            # command coasted while the reference was braking: on long or diagonal steps the approach crawled at
            # the coast speed of every distance (NED (2, 5, -8): rates x/y 1.73-1.75 x offline, attitude 1.60 x;
            # docs/history/flying-real-vehicles-sessions.md 11.9). A recovery keeps the coast cap.
            v_cap = speed_limit(dist, self.T, self.lag_xy_s, brk, self.margin_m)
            if a < 0.0 and not self.recovering:
                v_cap = max(v_cap, v_t + a * sxy.tau)
            v_max = max(v_cap, V_FLOOR_M_S)
            if self.recovering or braking or a < 0.0:
                sxy.a_max = max(a0, b) if self.recovering else a0
            elif ctl.output == "attitude":
                # the hold limit goes through v_max (v + a tau: the shaper accelerates at a) and a_max stays nominal:
                # the planar shaper also *brakes* with a_max (its curve counts on min(a_brake, a_max)), so a limit there
                # braked every approach at the hold's acceleration limit (NED (-0.52, 0.11, -0.78): 0.46, b 2.08 m/s^2)
                sxy.a_max = a0
                if a < a0 and not self.measured_stop:  # (measuredstop.py: the clamp on the measured state only)
                    v_max = min(v_max, max(v_t, 0.0) + max(a, A_FLOOR_M_S2) * sxy.tau)
                    limited = True
            else:
                # the rates output keeps it in a_max (so its braking too): braking at b from a small step's low speed
                # asks for pitch-back rates that _braking_rate_bound cuts, and the vehicle overshoots
                # (NED (1.19, 0.35, -1.55) @ 37: 0.7 -> 2.1 %, x 1.48 -> 1.68 x offline)
                sxy.a_max = max(min(a, a0), A_FLOOR_M_S2)
                limited |= a < a0
            sxy.v_max = min(self.vxy0, v_max)
        else:
            sxy.a_max, sxy.v_max = a0, self.vxy0
        if self.sync_on:
            self._sync_caps(sz, sxy)
        if self.sync is not None and not self.sync.complete:
            self.sync.grow(PLAN_TICKS_PER_TICK)        # the plan path, ahead of the flight (pathsync.py)
        if limited:
            self.n_limited += 1
        if self.recovering:
            self.n_recover_ticks += 1
            # done once the nominal braking curve can stop both axes again
            # (z: moving toward the target and stoppable, or at rest -- not while it moves away, past its target)
            ok_z = (sz.v * sz.v) / (2.0 * (dn0 if s > 0 else up0)) <= abs(d) if sz.v * s > 0.0 else \
                abs(sz.v) <= Z_REST_M_S
            vxy = math.hypot(sxy.vx, sxy.vy)
            ok_xy = vxy * vxy / (2.0 * a0) <= dist + 0.05
            if ok_z and ok_xy:
                self.recovering = False

    def xy_brake(self, ctl) -> float:
        """The horizontal deceleration the reference's braking curve counts on [m/s^2] (controller.update_position:
        the worst-case tilt room while z still moves -- braking a climb leaves little thrust to tilt -- else the
        envelope at hover), boosted while recovering."""
        a0 = self.xy0
        if hasattr(ctl, "_envelope_float"):
            sz, tz = ctl.shape_z, ctl.target[2]
            z_moving = abs(sz.v) > 1e-3 or abs(tz - sz.r) > 1e-3
            b = min(a0, ctl.budget_worst if z_moving else ctl._envelope_float(ctl.c.gravity_m_s2))
            b = max(b, 0.1)     # as update_position floors its braking plan: 0 with accel_max_z > g (robust.toml)
        else:
            b = a0
        return min(b * self.boost, self.xy_phys) if self.recovering else b

    def xy_braking(self, ctl, z_stop=None) -> Braking:
        """The horizontal stop after a freeze now (braking.py): while z still moves, the tilt room at the lowest
        vertical force z can still ask for until it is at rest (the last apply(): the hold at the z limit, then the
        reference's braking), the room at hover afterwards. A climb brakes at most at accel_z_down, and at most at
        k v_z (the z shaper's final linear region) from the speed it has after the hold: at 0.05 m/s, 5 mm below
        the target, it asks for no braking force, and the room is the hover one. Before, xy_brake's worst case
        (a climb braked at accel_z_down: 2.08 against 4.81 m/s^2 with fly's default gains) was counted for the
        whole stop as long as z moved at all: on NED (2, 5, -8) the x/y speed cap and acceleration limit held x/y
        to 1.64-1.75 x offline (docs/history/flying-real-vehicles-sessions.md 11.7). Both outputs (session 18: the
        rates output kept xy_brake's constant worst case until then -- a braking rate held through a freeze was once
        bounded only by tilt_safe, 1.46 m off the path on ArduPilot's rates 10 m step, history 11.7; the held-rate
        bounds, heldrates.py, bound it now, and the constant held a near-level 3.2 m move's cruise to 1.6 m/s, 1.72-1.75 x
        offline: docs/history/flying-real-vehicles-sessions.md §11.32, "Session 18 (lead)"). Not through RotorPy's torque-law inversion
        (lift_force_held False: the held-rate bounds are off there, and the two-stage stop took its rates turn NED
        (3, -2, -4) @ -135 frozen 0.6 s at 0.5 from 1.03 to 1.54 m off the path). Boosted while recovering. z_stop:
        (rest [s], (sign, speed after the hold)) in place of the last apply()'s (measuredstop.py: the measured
        vertical state)."""
        a0 = self.xy0
        z_rest_s, z_after = z_stop if z_stop is not None else (self._z_rest_s, self._z_after)
        if (ctl.output != "attitude" and not self.lift_force_held) or not hasattr(ctl, "_envelope_float"):
            return Braking(self.xy_brake(ctl))
        sz, tz = ctl.shape_z, ctl.target[2]
        g = ctl.c.gravity_m_s2
        env = ctl._envelope_float
        hover = max(min(a0, env(g)), 0.1)
        if abs(sz.v) > 1e-3 or abs(tz - sz.r) > 1e-3:
            worst = max(min(a0, ctl.budget_worst), 0.1)     # update_position's floor (robust.toml: 0)
            s, v_after = z_after
            down = getattr(ctl, "accel_z_down", None)
            if s > 0 and down is not None:       # a climb: its braking asks for at most min(down, k v) downward
                dec = min(down, sz.k * max(v_after, 0.0))
                up = self.accel_z_up0 if self.accel_z_up0 is not None else sz.a_max
                a1 = max(min(a0, env(g - dec), env(g + up)), worst)
            else:                                # a descent: its acceleration downward, the worst case stays
                a1 = worst
            # the x/y stop starts hold + reaction after now; the first stage lasts until z is at rest
            brk = Braking(a1, max(z_rest_s - self.T - self.lag_xy_s, 0.0), max(hover, a1))
        else:
            brk = Braking(hover)
        return brk.scaled(self.boost, self.xy_phys) if self.recovering else brk

    def recover(self, ctl, state) -> None:
        """The controller was just restarted at the measured `state` after a stall (its shapers reset there):
        make the references the feedback and the feed-forward see start *at the vehicle, on the new plan*.

        The raw shaper leads what the vehicle is asked to fly by the smoothing's half window and, under a
        LaggedReference (offboard/inner.py), by the inner-loop lag; reset, those stages would hold the restart
        point for ~0.3-0.5 s while the vehicle moves on at its measured speed, and the braking would reach it
        only that much later. So the raw shaper is rolled forward on the new plan (from the measured state, the
        braking limits of the recovery) by that lead, and the stages' buffers are filled with what they would
        hold had the reference always been on that plan."""
        self.recovering = True
        # on along the leg's plan path (pathsync.py; the roll-forward below is capped already). The attitude output
        # only: on the rates output the x/y reference held back by the sync is not followed (the held-rate bounds
        # cut the pitch-back) and the lift-off freezes ended farther off (session 11, d543105: listed rates 0.6 s @
        # 0.05, PX4 / ArduPilot (10, -10, -10) 0.55 / 0.75 -> 0.81 / 0.89 m; z ahead only: PX4 1.31 m)
        self.sync_on = self.sync is not None and self.sync.active and ctl.target == self._sync_leg
        preroll(self, ctl, "z", state)
        preroll(self, ctl, "xy", state)

    def _new_leg(self, ctl) -> None:
        """A new target: its plan path from where the raw references are, at rest, generated from now on (attitude
        output only, see recover())."""
        self._sync_leg, self.sync, self.sync_on = ctl.target, None, False
        if ctl.output != "attitude":
            return
        rz, rxy = _stages(ctl.shape_z)[0], _stages(ctl.shape_xy)[0]
        limits = (self.z0[0], self.z0[1], self.vz0, self.xy0, self.vxy0)
        sync = PathSync.planned(ctl, rz, rxy, (rxy.rx, rxy.ry, rz.r), limits, self)
        self.sync = sync if sync.active else None

    def _sync_caps(self, sz, sxy) -> None:
        """After a freeze: the speed cap on the axis ahead of the leg's plan path (pathsync.py), the raw shapers
        against the raw plan, until both are at the end of the leg."""
        rz, rxy = _stages(sz)[0], _stages(sxy)[0]
        sync = self.sync
        if sync is None or sync.done(rxy.rx, rxy.ry, rz.r):
            self.sync_on, sz.v_max = False, self.vz0
            return
        cz, cxy = sync.caps(rxy.rx, rxy.ry, rz.r, rxy.vx, rxy.vy, rz.v, V_FLOOR_M_S)
        sz.v_max = self.vz0 if cz is None else min(self.vz0, cz)
        if cxy is not None:
            sxy.v_max = min(sxy.v_max, cxy)
        if cz is not None or cxy is not None:
            self.n_sync_ticks += 1

    def _z_limit(self, ctl, st):
        """(sign toward the target, largest vertical acceleration toward it) at the measured state. A climb's limit
        may be negative (down to -brake): a climb too fast to be held must already brake, or the freeze holds it
        at hover and after the resume its braking takes the thrust to its floor and with it the tilt room x/y
        needs to stop (G12 PX4 attitude (-2.92, -0.59, -3.58) @ -29, vfreeze 0.6 @ 0.5, with the x/y hold limit
        through v_max: z 0.17 m short at 2.4 m/s up, 1.24 m off the path; 0.62 with this, 0.14 with clamp_command
        keeping the attitude; the attitude output only). A descent's stays >= 0 (its braking is more thrust, which
        leaves the room)."""
        up0, dn0 = self.z0
        d = ctl.target[2] - st[6]
        s = 1.0 if d >= 0.0 else -1.0
        brake = dn0 if s > 0 else up0
        if self.recovering:
            brake = min(brake * self.boost, self.z_phys[1] if s > 0 else self.z_phys[0])
        a = accel_limit(abs(d), s * st[7], self.T, RESUME_LAG_Z_S, brake, self.margin_m)
        # attitude output only: on the rates output it changed the listed rows by <= +0.02 x / +0.06 m (RESUME14) and
        # cost RotorPy's rates turn (hummingbird, PX4, NED (3, -2, -4) @ -135) y 1.92 -> 2.04 x, past its 2 x
        braking = s > 0 and st[7] * s > 0.0 and ctl.output == "attitude"
        return s, max(a, -brake if braking else 0.0)

    def clamp_command(self, ctl, st, phi: float, theta: float, u1: float, tilt: bool = True, scale: float = 1.0):
        """The setpoint as sent, (phi, theta, U1 [N]) in the measured heading, with the acceleration it asks
        *toward the target* (vertical; horizontal with tilt=True) cut to what may be held for the freeze at the
        measured distance and speed: the reference is limited (apply), but the feedback on a tracking error
        can still ask for more (a PX4 attitude freeze at 0.8 of the (3, -2, -4) step: the held 10 deg tilt
        toward a target 1.3 m away carried it 0.9 m past). Braking is never cut. With tilt=False (rates
        output) only the thrust, at the measured tilt. scale: the controller's thrust-scale estimate (the eso
        laws' kappa_hat: real thrust = scale x the model's), so the limit is on the acceleration the vehicle
        will really get, not on the model's; a U1 raised by 1/kappa_hat for a weak vehicle is not cut back."""
        c = ctl.c
        g = c.gravity_m_s2
        m = c.mass_kg / scale                            # U1 [N] -> real specific force: f = scale U1 / mass
        f = u1 / m
        cp, sp, ct, stt = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        axb, ayb, fz = f * cp * stt, -f * sp, f * cp * ct
        changed = False
        s, a_z = self._z_limit(ctl, st)
        if s * (fz - g) > a_z:                           # toward the target: what may be held
            fz_c = g + s * a_z
        else:                                            # a climb's braking beyond the plan's: what may be held
            cut = climb_brake_cut(self, ctl, st, g - fz) if self.climb_brake_cap else None
            fz_c = None if cut is None else g - cut
        if fz_c is not None:
            if tilt and fz_c > fz and cp * ct > 0.1:
                # more thrust than asked: the attitude asked is kept and the thrust along it raised. The position
                # loop tilts at its floored vertical force (0.1 g) while the altitude loop may ask U1 = 0, so the
                # horizontal acceleration of the thrust *asked* is nil; rebuilt from it, the setpoint was level:
                # after a resume that passed its z target climbing (G12 PX4 attitude (-3.68, 0.71, -2.10) @ 23,
                # vfreeze 0.6 @ 0.5) it flew level for ~0.8 s with the attitude reference 0.5 rad back and x
                # coasted 1.1 m past the target (1.09 m off the path; kept: 0.29 m)
                axb, ayb = fz_c * stt / ct, -fz_c * sp / (cp * ct)
            fz = fz_c
            changed = True
        if tilt:
            ex, ey = ctl.target[0] - st[8], ctl.target[1] - st[10]
            dist = math.hypot(ex, ey)
            if dist > 0.05:
                cps, sps = math.cos(st[4]), math.sin(st[4])
                ux, uy = (cps * ex + sps * ey) / dist, (-sps * ex + cps * ey) / dist
                v_t = (st[9] * ex + st[11] * ey) / dist
                brk = measured_xy_braking(self, ctl, st) if self.measured_stop else self.xy_braking(ctl)
                lim = max(accel_limit(dist, v_t, self.T, self.lag_xy_s, brk, self.margin_m), 0.0)
                a_t = axb * ux + ayb * uy
                if a_t > lim:
                    axb, ayb = axb - (a_t - lim) * ux, ayb - (a_t - lim) * uy
                    changed = True
        self._az_sent = fz - g                           # the vertical acceleration a freeze now would hold
        if not changed:
            return phi, theta, u1
        self.n_cmd_limited += 1
        if not tilt:                                     # rates: thrust along the measured body axis
            return phi, theta, m * fz / max(cp * ct, 0.1)
        fz = max(fz, 0.05 * g)
        fn = math.sqrt(axb * axb + ayb * ayb + fz * fz)
        return math.asin(max(-1.0, min(1.0, -ayb / fn))), math.atan2(axb, fz), m * fn

    def as_dict(self) -> dict:
        return {"freeze_hold_s": self.hold_s, "freeze_margin_m": self.margin_m,
                "freeze_limited_ticks": self.n_limited, "freeze_recovery_ticks": self.n_recover_ticks,
                "freeze_rate_limited_ticks": self.n_rate_limited, "freeze_side_limited_ticks": self.n_side_limited,
                "freeze_command_limited_ticks": self.n_cmd_limited,
                "freeze_excess_limited_ticks": self.n_excess_limited, "freeze_sync_ticks": self.n_sync_ticks,
                "freeze_speed_limited_ticks": self.n_speed_limited}
