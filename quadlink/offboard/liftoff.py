"""A step that starts on the ground: it is sent level until it has left the ground, and its references wait for a
vehicle that does not leave (attitude / rates outputs; docs/history/flying-real-vehicles-sessions.md 11.11).

Why. On its skids a vehicle cannot tilt (the ground holds it flat), so a tilt setpoint is an attitude error the
autopilot's attitude loop answers with its largest torque. Where the mixer does not keep thrust priority -- RotorPy's
controllers: its allocator's rotor forces are clipped at 0 and the top -- the collective that was to lift the
vehicle goes into that torque. Measured on RotorPy's px4_sihsim_quadx (1 kg, thrust-to-weight 2.0, 50 ms motors,
RotorPy's attitude PD kp 544 / kd 46.6; RotorPy's ground contact zeroes the rates and flattens the attitude every
step, so the error never shrinks): 1.6 x its weight with 0.05 rad of pitch asked for holds it on the ground
(rotors 363 / 705 rad/s; level: airborne after 0.12 s). In the matrix's NED (3, -2, -4), attitude output, it sat
there 2.7 s at setpoints up to 0.87 (hover 0.49) while the x reference ran to 2.7 m and the z reference to 4 m; after
lift-off x overshot 38 % and settled after 23.6 s (10 x offline). The autopilots' own take-offs never tilt on the
ground (ArduPilot holds the attitude target level while landed, PX4's take-off ramps the thrust before it lets the
attitude loop tilt).

What. A vehicle that has been sent more than LIFT_FORCE_FRACTION of its weight for longer than PINNED_S in all while it
is still on the ground (below AIRBORNE_M over where the leg started) is held there by its own attitude loop: from then
until it has lifted off (loop.LIFTOFF_M above the start: loop._start_step's liftoff_z) the roll/pitch sent is level
and quadlink's tilt command filter is held at level, so the tilt grows from level once it is up. A vehicle that
leaves the ground with the thrust it is sent never trips it (the bundled PX4 and ArduPilot with the OS4 and its heavier
0.85 kg variant with 40 ms of thrust lag leave 1 cm after at most 0.16 s above 1.2 x the weight); sending those level
on the ground, unconditionally, was tried and not kept: it cost the nominal OS4 (2, 0, -2) @ 90 deg 1.36 -> 1.54 x
offline (the bundled vehicles start tilting on the ground). If the vehicle still does not leave -- the z reference the
feedback tracks runs STUCK_MARGIN_M above it -- the controller restarts at the measured state (references, filters,
observer: loop.restart, as after a stall), so its references start again from where the vehicle is instead of
running away from it.
"""
from __future__ import annotations

from quadlink.core.model import Z

STUCK_MARGIN_M = 0.5          # z reference above a vehicle still on the ground: it is not leaving with this thrust
LIFT_FORCE_FRACTION = 1.2     # of the weight: a thrust that lifts any vehicle that can tilt freely ...
PINNED_S = 0.2                # ... this long in all (the bundled vehicles: <= 0.16 s) and still on the ground: held there
AIRBORNE_M = 0.01             # above where the leg started: off the ground (RotorPy's ground contact is 1 mm)
LIFTOFF_M = 0.05              # a step that started on the ground has lifted off this far above its start [m]
#                               (loop._start_step's liftoff_z = the leg's start + this; loop imports it from here)


class LiftoffGuard:
    """Per flight: check(f, st, liftoff_z) each attitude/rates tick before the position loop; `level` while to send level."""

    def __init__(self, margin_m: float = STUCK_MARGIN_M):
        if not (isinstance(margin_m, float | int) and 0.0 < margin_m < 10.0):
            raise ValueError(f"lift-off margin must be in (0, 10) m, got {margin_m!r}")
        self.margin_m = float(margin_m)
        self.level = False            # send level roll/pitch (on the ground)
        self.restarts = 0             # how often the references were restarted on the ground (metrics)
        self._lifted = None           # the liftoff_z the vehicle has passed (a leg's guard ends at its lift-off)
        self._leg = None              # the liftoff_z of the leg being watched
        self._pinned_s = 0.0          # time on the ground above LIFT_FORCE_FRACTION x the weight [s]

    def check(self, f, st, liftoff_z: float | None) -> bool:
        """Whether to send level (the vehicle, model 12-list st, has been pinned to the ground of a leg that started
        there and has not lifted off yet); then restart the controller at st when its z reference has run away from
        it (module docstring). Once the vehicle has lifted off the guard is off until a new leg sets another
        liftoff_z."""
        ctl = f.ctl
        if liftoff_z is None or liftoff_z == self._lifted or st[Z] >= liftoff_z:
            if liftoff_z is not None and st[Z] >= liftoff_z:
                self._lifted = liftoff_z
            self.level, self._pinned_s, self._leg = False, 0.0, liftoff_z
            return False
        if liftoff_z != self._leg:                  # a new leg from the ground
            self.level, self._pinned_s, self._leg = False, 0.0, liftoff_z
        if not self.level:
            on_ground = st[Z] < liftoff_z - LIFTOFF_M + AIRBORNE_M
            lifting = ctl.u[0] > LIFT_FORCE_FRACTION * ctl.airframe.weight_N if hasattr(ctl, "u") else False
            if on_ground and lifting:
                self._pinned_s += f.dt
            if self._pinned_s <= PINNED_S:
                return False
            self.level = True
            f.say(f"lift-off: {self._pinned_s:.2f} s on the ground above {LIFT_FORCE_FRACTION:g} x the weight: sent "
                  "level until it has lifted off")
        for filt in (getattr(ctl, "filt_phi", None), getattr(ctl, "filt_theta", None)):
            if filt is not None:              # the tilt sent after lift-off grows from level, not from a jump
                filt.reset(0.0)
        zr = ctl.position_ref[6] if hasattr(ctl, "position_ref") else st[Z]
        if zr - st[Z] > self.margin_m:
            from quadlink.offboard.loop import restart
            restart(ctl, st, ctl.target, ctl.yaw_target)
            self.restarts += 1
            if self.restarts == 1:
                f.say(f"lift-off: still on the ground {zr - st[Z]:.2f} m below its z reference; the references "
                      "restart from the vehicle")
        return True
