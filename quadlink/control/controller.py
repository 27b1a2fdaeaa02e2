"""The full cascade: step shaper -> altitude SMC (U1) + position loop -> (phi_d, theta_d) -> command
filter -> attitude SMC (U2, U3, U4). Paper frame (z up, NWU, FLU). One tick = 1/rate_hz seconds.

As a Controller (quadlink.control.protocol; build it with quadlink.control.make_controller):
    ctl = SMCController(airframe, gains, rate_hz=250.0, output="wrench")    # | "attitude" | "rates"
    ctl.reset(state, Reference((10, 10, 10)))                                 # state: VehicleState
    cmd = ctl.update(state, reference, t_s)        # BodyWrench | ThrustAttitude | ThrustRates (by `output`)
    ctl.internals()                                # {"s2_rad_s": ..., "ex_m": ..., "phi_ref_rad": ...}

The cascade's stages, on the model's 12-list (paper frame), for the protocol methods above and for the
simulated autopilot's onboard modes (which track attitude/rate setpoints with the same laws):
    ctl.start(x, target_xyz, yaw_rad)      restart references/filters at x (the old reset)
    ctl.step(x, omega_rel)                 -> (U1, U2, U3, U4)               full position control
    ctl.update_position(x)                 -> (phi_d, theta_d, psi_d, U1)   position/altitude only
    ctl.update_attitude(x, om, phi_d, theta_d, psi_d, U1)  -> U1..U4      attitude SMC for a given target
    ctl.update_rates(x, om, p_d, q_d, r_d, U1)             -> U1..U4      second backstepping step only
After step()/update_attitude(), ctl.rate_command holds the first backstepping step's body rates (eq 25
corrected) for the "rates" output, ctl.attitude_ref the filtered attitude target.

The paper's laws exactly as printed are a variant, AsPrintedSMC (controller name "smc-as-printed").
Everything also runs on arrays (ops=ARRAY, coefficient/gain fields as (N,) arrays) for batch simulation.
"""
from __future__ import annotations

import math

from quadlink.core.model import PHI, PSI, THETA, Coefficients, coefficients
from quadlink.core.ops import SCALAR, wrap_angle
from quadlink.core.params import Airframe, Gains
from quadlink.control import budget as budgets, feedforward, laws, rotorceiling, smc, windpush, xyshare
from quadlink.control.budget import stop_time  # noqa: F401  (re-exported: tests, docs)
from quadlink.control.observer import AttitudeObserver, TranslationalObserver
from quadlink.control.tilthold import hold_tilt
from quadlink.control.protocol import OUTPUT_STAGES, Reference, ThrustAttitude, ThrustRates, wrench
from quadlink.control.reference import CommandFilter, PlanarShaper, StepShaper
from quadlink.core.state import StateBatch, VehicleState

# What the references may take of the envelope and what the feedback keeps: quadlink/control/budget.py.
AS_PRINTED = (False, True, "altitude", "attitude")

REFERENCES = ("shaped", "step")
CEILING_MIN = 0.5       # the attitude-priority ceiling never drops below half the thrust ceiling


class SMCController:
    """The paper's corrected SMC cascade as a Controller (quadlink.control.protocol)."""
    name = "smc"
    as_printed = False           # which of the paper's printed laws replace the corrected ones (AsPrintedSMC)

    def __init__(self, airframe: Airframe, gains: Gains, rate_hz: float = 250.0, *, output: str = "wrench",
                 reference: str | None = None, ops=SCALAR, coeffs: Coefficients | None = None):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
        if output not in OUTPUT_STAGES:
            raise ValueError(f"output must be one of {', '.join(OUTPUT_STAGES)}, got {output!r}")
        self.output, self.rate_hz = output, float(rate_hz)
        as_printed = self.as_printed
        reference = reference or ("step" if as_printed else "shaped")
        if reference not in REFERENCES:
            raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {reference!r}")
        self.airframe, self.gains, self.ops = airframe, gains, ops
        self.c = coeffs if coeffs is not None else coefficients(airframe)
        self.dt = 1.0 / rate_hz
        self.reference = reference
        # which of the paper's printed laws to use: eq (38)/(41) for altitude, (30)/(35) for attitude
        self.printed_altitude = as_printed in (True, "altitude")
        self.printed_attitude = as_printed in (True, "attitude")
        g = gains
        self.switch_kind, self.phi = g.function, g.boundary_layer
        self._switch = smc.switch_function(g.function, g.boundary_layer, ops)
        # the sliding law of every loop and, for the observer laws, the disturbance estimates (laws.py)
        if not isinstance(g.law, str):
            raise ValueError("gains field law must be the same for every vehicle of a batch")
        self.law = laws.check_law(g.law)
        self.loop = laws.loop_laws(g, laws.LAWS[self.law][0], self._switch, self.dt, ops)
        self.observe = laws.uses_observer(self.law)
        self.obs_tr = TranslationalObserver(g, self.dt, self.c.gravity_m_s2, self.c.mass_kg, ops) \
            if self.observe else None
        self.obs_att = AttitudeObserver(g, self.dt, ops) if self.observe else None
        shaped = reference == "shaped"
        self.envelope_fraction = g.envelope_fraction
        az_up = g.accel_max_z_m_s2
        # accel_max_z_down_m_s2 = 0 means "same as accel_max_z_m_s2" (the symmetric limit, the default)
        dn = g.accel_max_z_down_m_s2
        az_dn = (dn if dn > 0 else az_up) if isinstance(dn, (int, float)) else ops.where(dn > 0, dn, az_up)
        self.shape_xy = PlanarShaper(g.speed_max_xy_m_s, g.accel_max_xy_m_s2, self.dt, ops, shaped,
                                     g.jerk_filter_s)
        bd = g.accel_max_z_brake_descent_m_s2          # 0 = the up limit (None)
        bd = (bd if bd > 0 else None) if isinstance(bd, float) else ops.where(bd > 0, bd, az_up)
        self.shape_z = StepShaper(g.speed_max_z_m_s, az_up, self.dt, ops, shaped, g.jerk_filter_s, az_dn,
                                  g.shaper_gain_z_1_s, bd)
        self.accel_z_up, self.accel_z_down = az_up, az_dn
        budgets.setup(self, g, rate_hz)     # reserves, x/y feedback delay, tilt lead, the descent's held braking
        feedforward.setup(self, g)           # the attitude command's lead for the feedforward's tilt (lag compensation)
        self.ceiling = 1.0                   # attitude-priority share of the thrust ceiling (update_position)
        wn, zeta = g.attitude_filter_wn_rad_s, g.attitude_filter_zeta
        self.filt_phi = CommandFilter(wn, zeta, self.dt, ops=ops)
        self.filt_theta = CommandFilter(wn, zeta, self.dt, ops=ops)
        self.filt_psi = CommandFilter(wn, zeta, self.dt, wrap=True, ops=ops)
        self.tan_tilt = math.tan(math.radians(g.tilt_max_deg)) if ops is SCALAR else ops.tan(
            g.tilt_max_deg * (math.pi / 180.0))
        # max specific thrust the controller may ask for [m/s^2]: the model's, times the thrust ceiling
        self.f_max = self.airframe_thrust_max() / self.c.mass_kg
        if not (isinstance(g.thrust_ceiling_fraction, float) and g.thrust_ceiling_fraction == 1.0):
            self.f_max = self.f_max * g.thrust_ceiling_fraction
        # worst case over a vertical move: braking a climb at the full vertical reference acceleration
        gz = self.c.gravity_m_s2
        self.budget_worst = ops.minimum(self._envelope(gz - budgets.low_z(self)), self._envelope(gz + az_up))
        self.cos_min = 0.1                      # floor on cos(phi)cos(theta) in eq (41) (errata E22)
        self.target = (0.0, 0.0, 0.0)
        self.yaw_target = 0.0
        # an unshaped reference with its derivatives ((x, y, z), velocity, acceleration; paper frame), used as is
        # instead of the shapers' (Reference.shaped=False: a trajectory; None = shape a step to `target`)
        self.track = None
        # internals of the last tick, for logging (paper's names; E21: we index s by the state it acts on)
        self.e = (0.0,) * 6          # z1, z3, z5, z7, e_x, e_y
        self.s = (0.0,) * 6          # s2, s4, s6, s8, s_x, s_y
        self.sw = (0.0,) * 6
        self.attitude_ref = (0.0, 0.0, 0.0)     # filtered phi_d, theta_d, psi_d [rad]
        self.attitude_cmd = (0.0, 0.0, 0.0)     # unfiltered (position-loop output) [rad]
        self.rate_command = (0.0, 0.0, 0.0)     # eq (25) virtual controls p_d, q_d, r_d [rad/s]
        self.position_ref = (0.0,) * 9          # (x, x_dot, x_ddot, y, ..., z, ...)
        self.u = (0.0,) * 4

    # ----------------------------------------------------------------------------------------------
    def start(self, state, target_xyz=None, yaw_rad=None):
        """Start from the model's 12-list `state` (paper frame): references at the current pose, filters at rest."""
        self.shape_xy.reset(state[8], state[10], state[9], state[11])
        self.shape_z.reset(state[6], state[7])
        if self.delay_xy is not None:
            self.delay_xy[0].reset(state[8], state[9])
            self.delay_xy[1].reset(state[10], state[11])
        self.filt_phi.reset(state[PHI])
        self.filt_theta.reset(state[THETA])
        self.filt_psi.reset(state[PSI])
        for law in self.loop.values():
            law.reset()
        self.ceiling = 1.0                   # attitude-priority share of the thrust ceiling (update_position)
        self.ff_tilt_prev = None
        if self.observe:
            self.obs_tr.reset(state)
            self.obs_att.reset(state)
            windpush.reset(self)             # the wind's push regression starts with d_hat (control/windpush.py)
        self.set_target(*(target_xyz if target_xyz is not None else (state[8], state[10], state[6])),
                        yaw_rad=state[PSI] if yaw_rad is None else yaw_rad)

    def set_target(self, x, y, z, yaw_rad=0.0):
        self.target = (x, y, z)
        self.yaw_target = yaw_rad

    # ----------------------------------------------------------------------------------------------
    def update_position(self, state):
        """Altitude SMC (eqs 36-41) and our position loop; returns (phi_d, theta_d, psi_d, U1 [N])."""
        ops, g, c = self.ops, self.gains, self.c
        tx, ty, tz = self.target
        gz = c.gravity_m_s2
        f_max = self.f_max
        tan_tilt = self.tan_tilt
        observe = self.observe
        if observe:
            # disturbance estimates (observer.py): thrust scale kappa_hat, horizontal d_hat [m/s^2]; the
            # reference gets the *estimated* envelope minus the feedback reserve (docs/control.md, "Reserve")
            kappa, dxh, dyh = self.obs_tr.correct(state)
            f_max = rotorceiling.observe(self, kappa) * f_max     # (the learned rotor ceiling, 0 = off)
            coupled, c_on = budgets.cap_climb(self, f_max)
        # references: z first, then x/y with the tilt budget the vertical reference leaves (docs/control.md)
        tz = budgets.govern_z(self, state, tz)       # the plan's lead bounded; a lagging climb's aim (0 = off)
        rz, vzr, azr = self.shape_z.step(tz)
        shz = self.shape_z
        # budget from the *unsmoothed* vertical acceleration: x/y and z references are smoothed by the same
        # moving average, which preserves |a_h| <= c (g + a_z) (docs/control.md, "Reference")
        fz_r = gz + shz.a
        # while z still moves, the horizontal braking curve may only count on the worst-case budget
        if observe:
            budget, a_brake = budgets.observer_budget(self, tz, fz_r, f_max, dxh, dyh, coupled, c_on, state)
        elif ops is SCALAR:                      # same values as the ops path below, fewer calls
            budget = self._envelope_float(fz_r)
            a_brake = self.budget_worst if (abs(shz.v) > 1e-3 or abs(tz - shz.r) > 1e-3) else budget
        else:
            budget = self._envelope(fz_r)
            z_moving = ops.maximum(ops.fabs(shz.v), ops.fabs(tz - shz.r)) > 1e-3
            a_brake = ops.where(z_moving, self.budget_worst, budget)
        rx, vxr, axr, ry, vyr, ayr = self.shape_xy.step(tx, ty, budget, a_brake)
        if self.delay_xy is not None:                            # the feedback's reference lags, the feedforward not
            (rx, vxr), (ry, vyr) = feedforward.delayed_xy(self, rx, vxr, ry, vyr, azr)
        trk = self.track
        if trk is not None:                                      # the paper's laws take the reference's
            (rx, ry, rz), (vxr, vyr, vzr), (axr, ayr, azr) = trk  # derivatives: a trajectory's, exact
        self.position_ref = (rx, vxr, axr, ry, vyr, ayr, rz, vzr, azr)
        phi, th, psi = state[0], state[2], state[4]
        sw = self._switch
        # altitude, eqs (36)-(41)
        a7, k7, k8 = g.alpha_z_1_s, g.k_switch_z_m_s2, g.k_linear_z_1_s
        e7 = rz - state[6]                                               # eq (36)
        if self.printed_altitude:
            s8 = smc.surface_as_printed_altitude(e7, state[7], vzr, a7)  # eq (38) as printed
            sw8 = sw(s8)
            az = smc.accel_as_printed_altitude(e7, s8, a7, k7, k8, sw8)  # eq (41) as printed
        else:
            # eq (38), E18; the law (eq (41), E19, for "paper"; laws.py)
            az, s8, sw8 = self.loop["z"].accel(e7, smc.surface(e7, state[7], vzr, a7), azr, a7, k7, k8)
        # position loop [ours]: the same backstepping-SMC law on x and y (docs/control.md)
        axy, kxy, kxyl = g.alpha_xy_1_s, g.k_switch_xy_m_s2, g.k_linear_xy_1_s
        ex, ey = rx - state[8], ry - state[10]
        ax, sx, swx = self.loop["x"].accel(ex, smc.surface(ex, state[9], vxr, axy), axr, axy, kxy, kxyl)
        ay, sy, swy = self.loop["y"].accel(ey, smc.surface(ey, state[11], vyr, axy), ayr, axy, kxy, kxyl)
        if observe:                                              # cancel the estimated disturbance
            ax, ay = ax - dxh, ay - dyh
        # exact thrust-direction inversion with tilt and thrust limits
        if observe:
            # the z feedback may not take the thrust the x/y reference was budgeted (its planned acceleration
            # plus the disturbance estimate): otherwise a vehicle that lags its climb leaves x/y no tilt at all,
            # the horizontal error grows while the reference runs on, and the catch-up overshoots (+ the x/y
            # feedback's own share, xy_feedback_share_m_s2: control/xyshare.py)
            top = xyshare.fz_top(self, f_max, axr, ayr, dxh, dyh, ax, ay, state[9], state[11], state[7])
            az = ops.minimum(az, top - gz)
        fz = ops.clip(gz + az, 0.1 * gz, f_max)                  # vertical specific force [m/s^2]
        lead = getattr(shz, "lead_accel_m_s2", None) if trk is None else None  # offboard: z ref. delayed by the
        if lead is None and trk is None and self.tilt_lead is not None:        # the tilt on the falling thrust ahead
            lead = budgets.tilt_lead(self, azr, s8)
        if lead is not None:                                      # inner-loop lag (offboard/inner.py): the
            fz = ops.clip(gz + az + (lead - azr), 0.1 * gz, f_max)  # tilt meets the thrust of then
        cpsi, spsi = ops.cos(psi), ops.sin(psi)
        axb, ayb = cpsi * ax + spsi * ay, -spsi * ax + cpsi * ay  # heading frame
        ah = ops.sqrt(axb * axb + ayb * ayb)
        ah_lim = ops.minimum(fz * tan_tilt, ops.sqrt(ops.maximum(f_max * f_max - fz * fz, 0.0)))
        scale = ops.where(ah > ah_lim, ah_lim / ops.maximum(ah, 1e-12), 1.0)
        axb, ayb = axb * scale, ayb * scale
        fnorm = ops.sqrt(axb * axb + ayb * ayb + fz * fz)
        phi_c = ops.asin(ops.clip(-ayb / fnorm, -1.0, 1.0))     # from (15): n' = (c_phi s_th, -s_phi, c_phi c_th)
        th_c = ops.atan2(axb, fz)
        phi_c, th_c = feedforward.tilt_lead(self, phi_c, th_c, axr, ayr, azr, cpsi, spsi)
        phi_c, th_c = hold_tilt(self, g, phi_c, th_c, gz + az)  # held at low collective (tilthold.py; 0 = off)
        cc = ops.maximum(ops.cos(phi) * ops.cos(th), self.cos_min)
        u1_max = self.f_max * c.mass_kg
        k_att = g.ceiling_attitude_gain_s_rad
        if not (isinstance(k_att, float) and k_att == 0.0):     # attitude priority by feedback (params.py)
            s_att = ops.maximum(ops.fabs(self.s[0]), ops.fabs(self.s[1]))      # last tick's s2, s4
            want = ops.clip(1.0 - k_att * s_att / g.thrust_ceiling_fraction, CEILING_MIN, 1.0)
            # fast attack, slow release
            self.ceiling = ops.minimum(want, self.ceiling + self.dt * g.ceiling_recovery_1_s)
            u1_max = u1_max * self.ceiling
        if observe:                                  # kappa_hat: the thrust the model believes is kappa x real
            u1 = ops.clip(c.mass_kg * (gz + az) / (cc * kappa), 0.0, u1_max)
            self.obs_tr.predict(state, u1)
        else:
            u1 = ops.clip(c.mass_kg * (gz + az) / cc, 0.0, u1_max)   # eq (41)
        self.attitude_cmd = (phi_c, th_c, self.yaw_target)
        e, s_, w_ = self.e, self.s, self.sw
        self.e = (e[0], e[1], e[2], e7, ex, ey)
        self.s = (s_[0], s_[1], s_[2], s8, sx, sy)
        self.sw = (w_[0], w_[1], w_[2], sw8, swx, swy)
        return phi_c, th_c, self.yaw_target, u1

    def _envelope(self, fz, f_max=None):
        """The reference envelope at vertical specific force fz [m/s^2] (budget.envelope)."""
        return budgets.envelope(self, fz, f_max)

    def _envelope_float(self, fz):
        return budgets.envelope_float(self, fz)

    def airframe_thrust_max(self):
        c = self.c
        return 4.0 * c.thrust_coeff_N_s2 * c.omega_max_rad_s * c.omega_max_rad_s

    def update_attitude(self, state, omega_rel, phi_d, theta_d, psi_d, u1):
        """Attitude SMC (eqs 22-35, corrected) for a commanded attitude; returns (U1, U2, U3, U4)."""
        ops, g, c = self.ops, self.gains, self.c
        pr, pdr, pddr = self.filt_phi.step(phi_d)
        tr, tdr, tddr = self.filt_theta.step(theta_d)
        yr, ydr, yddr = self.filt_psi.step(psi_d)
        self.attitude_ref = (pr, tr, yr)
        p, q, r = state[1], state[3], state[5]
        a1, a2, a3, a4, a5 = c.a1, c.a2, c.a3, c.a4, c.a5
        al1, al2, al3 = g.alpha_roll_1_s, g.alpha_pitch_1_s, g.alpha_yaw_1_s
        z1 = pr - state[0]                                   # eq (22)
        z3 = tr - state[2]                                   # eq (31)
        z5 = wrap_angle(yr - state[4], ops)                  # eq (33)
        s2 = smc.surface(z1, p, pdr, al1)                    # eq (27), E15
        s4 = smc.surface(z3, q, tdr, al2)                    # eq (32)
        s6 = smc.surface(z5, r, ydr, al3)                    # eq (34)
        if self.printed_attitude:                            # eqs (30), (35) as printed (E17)
            sw = self._switch
            sw2, sw4, sw6 = sw(s2), sw(s4), sw(s6)
            v2 = smc.accel_as_printed_attitude(z1, s2, al1, g.k_switch_roll_rad_s2, g.k_linear_roll_1_s, sw2)
            v4 = smc.accel_as_printed_attitude(z3, s4, al2, g.k_switch_pitch_rad_s2, g.k_linear_pitch_1_s, sw4)
            v6 = smc.accel_as_printed_attitude(z5, s6, al3, g.k_switch_yaw_rad_s2, g.k_linear_yaw_1_s, sw6)
        else:                          # eqs (30), (35) corrected (E16, E17) for "paper"; the robust laws: laws.py
            lp = self.loop
            v2, s2, sw2 = lp["roll"].accel(z1, s2, pddr, al1, g.k_switch_roll_rad_s2, g.k_linear_roll_1_s)
            v4, s4, sw4 = lp["pitch"].accel(z3, s4, tddr, al2, g.k_switch_pitch_rad_s2, g.k_linear_pitch_1_s)
            v6, s6, sw6 = lp["yaw"].accel(z5, s6, yddr, al3, g.k_switch_yaw_rad_s2, g.k_linear_yaw_1_s)
            if self.observe:                                 # cancel the estimated angular disturbance
                d2, d4, d6 = self.obs_att.correct(state)
                v2, v4, v6 = v2 - d2, v4 - d4, v6 - d6
                self.obs_att.predict(v2, v4, v6)
        u2 = (v2 - a1 * q * r - a2 * q * omega_rel) / c.b1   # eq (30)
        u3 = (v4 - a3 * p * r - a4 * p * omega_rel) / c.b2   # eq (35), U3
        u4 = (v6 - a5 * p * q) / c.b3                        # eq (35), U4
        self.rate_command = (pdr + al1 * z1, tdr + al2 * z3, ydr + al3 * z5)   # eq (25), E15
        self.e = (z1, z3, z5) + self.e[3:]
        self.s = (s2, s4, s6) + self.s[3:]
        self.sw = (sw2, sw4, sw6) + self.sw[3:]
        self.u = rotorceiling.mixed(self, (u1, u2, u3, u4))   # at the learned rotor ceiling (0 = off)
        return self.u

    def update_rates(self, state, omega_rel, p_d, q_d, r_d, u1):
        """Second backstepping step only (z = 0): track body rates; returns (U1, U2, U3, U4).

        s = rate - rate_d, and the corrected law with e = 0 gives accel = -(alpha + k_lin) s - k_sw sw(s)."""
        g, c = self.gains, self.c
        p, q, r = state[1], state[3], state[5]
        s2, s4, s6 = p - p_d, q - q_d, r - r_d
        sw = self._switch
        sw2, sw4, sw6 = sw(s2), sw(s4), sw(s6)
        v2 = smc.accel_command(0.0, s2, 0.0, g.alpha_roll_1_s, g.k_switch_roll_rad_s2, g.k_linear_roll_1_s, sw2)
        v4 = smc.accel_command(0.0, s4, 0.0, g.alpha_pitch_1_s, g.k_switch_pitch_rad_s2, g.k_linear_pitch_1_s, sw4)
        v6 = smc.accel_command(0.0, s6, 0.0, g.alpha_yaw_1_s, g.k_switch_yaw_rad_s2, g.k_linear_yaw_1_s, sw6)
        u2 = (v2 - c.a1 * q * r - c.a2 * q * omega_rel) / c.b1
        u3 = (v4 - c.a3 * p * r - c.a4 * p * omega_rel) / c.b2
        u4 = (v6 - c.a5 * p * q) / c.b3
        self.s = (s2, s4, s6) + self.s[3:]
        self.sw = (sw2, sw4, sw6) + self.sw[3:]
        self.u = (u1, u2, u3, u4)
        return self.u

    def step(self, state, omega_rel):
        """One full tick on the model's 12-list: position/altitude then attitude; returns (U1 [N], U2, U3, U4 [N m])."""
        phi_d, th_d, psi_d, u1 = self.update_position(state)
        return self.update_attitude(state, omega_rel, phi_d, th_d, psi_d, u1)

    def lyapunov(self):
        """(V_roll, V_pitch, V_yaw, V_z) = (e^2 + s^2)/2 per axis, eqs (28), (39), for the last tick."""
        e, s = self.e, self.s
        return tuple(smc.lyapunov(e[i], s[i]) for i in range(4))

    # -- the Controller protocol (quadlink.control.protocol) -------------------------------------------
    def reset(self, state: VehicleState | StateBatch, reference: Reference) -> None:
        """Restart at `state` (shapers at its pose, filters at rest) heading for `reference`."""
        if not isinstance(state, (VehicleState, StateBatch)):
            raise TypeError(f"reset() takes a VehicleState or StateBatch, got {type(state).__name__} "
                            "(the model's 12-list goes to start())")
        p = reference.position_m
        self.start(state.model_view(), (p[0], p[1], p[2]), reference.yaw_rad)
        self._ref = reference

    def update(self, state: VehicleState | StateBatch, reference: Reference, t_s: float):
        """One tick; the Command of this controller's `output` stage (t_s unused: the SMC ticks at rate_hz)."""
        x = state.model_view()
        if reference is not self._ref:
            p = reference.position_m
            self.set_target(p[0], p[1], p[2], reference.yaw_rad)
            self.track = None if reference.shaped else (tuple(p), tuple(reference.velocity_m_s),
                                                        tuple(reference.acceleration_m_s2))
            self._ref = reference
        om = state.omega_rel_rad_s
        out = self.output
        if out == "wrench":
            u = self.step(x, om)
            return wrench(u[0], (u[1], u[2], u[3]))
        phi_d, th_d, psi_d, u1 = self.update_position(x)
        self.update_attitude(x, om, phi_d, th_d, psi_d, u1)      # the command filter and eq (25)'s rates
        if out == "attitude":
            return ThrustAttitude(u1, self.attitude_ref, self.rate_command)
        return ThrustRates(u1, self.rate_command)

    def internals(self) -> dict:
        """The last tick's sliding variables, errors, references (paper names, E21 indexing; units in names)."""
        return dict(zip(SMC_INTERNALS, self.internals_values()))

    def internals_values(self) -> tuple:
        pr = self.position_ref
        return (*self.s, *self.e, *self.attitude_ref, pr[0], pr[3], pr[6], *self.rate_command, *self.u)

    _ref = None


# internals() names: sliding variables s2 s4 s6 (attitude) s8 (z) s_x s_y; errors z1 z3 z5 z7 e_x e_y;
# filtered attitude reference; shaped position reference; eq (25) rate command; U1..U4 asked for
SMC_INTERNALS = ("s2_rad_s", "s4_rad_s", "s6_rad_s", "s8_m_s", "sx_m_s", "sy_m_s",
                 "z1_rad", "z3_rad", "z5_rad", "z7_m", "ex_m", "ey_m",
                 "phi_ref_rad", "theta_ref_rad", "psi_ref_rad", "x_ref_m", "y_ref_m", "z_ref_m",
                 "p_cmd_rad_s", "q_cmd_rad_s", "r_cmd_rad_s", "U1_N", "U2_N_m", "U3_N_m", "U4_N_m")


SMCController.internals_names = SMC_INTERNALS  # type: ignore[attr-defined]  # the protocol's class attribute


class AsPrintedSMC(SMCController):
    """The paper's laws exactly as printed (docs/control.md, E17/E18): the altitude law of eqs (38)/(41),
    the attitude laws of eqs (30)/(35), or both. They are unstable (the vehicle falls / tumbles); kept so the
    documentation and the tests can show it. Default reference: the paper's raw step."""
    name = "smc-as-printed"

    def __init__(self, airframe: Airframe, gains: Gains, rate_hz: float = 250.0, *, which="all", **kw):
        which = {"all": True, True: True}.get(which, which)
        if which not in AS_PRINTED[1:]:
            raise ValueError(f"as_printed must be one of all, altitude, attitude, got {which!r}")
        self.as_printed = which
        super().__init__(airframe, gains, rate_hz, **kw)
