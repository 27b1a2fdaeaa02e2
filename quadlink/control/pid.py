"""A cascaded PID position controller after PX4's multicopter controllers, as a Controller (protocol.py).

The algorithms and default gains of PX4-Autopilot (v1.14/v1.15 parameter defaults; docs/control.md, "PID")
carried over to the paper frame (world NWU z up, body FLU) and physical units:

    mc_pos_control   position P -> velocity setpoint (+ feed-forward, horizontal limit by ControlMath::
                     constrainXY, vertical up/down limits) -> velocity PID with acceleration feed-forward
                     (D on the low-passed velocity derivative) -> acceleration -> thrust direction
                     (a_x, a_y, g) normalized, tilt-limited (ControlMath::limitTilt), collective thrust
                     (g + a_z)/cos(tilt), vertical-first saturation with a horizontal margin, vertical
                     anti-windup by clamping, horizontal tracking anti-windup (gain 2/K_v), |I_z| <= g
    thrust vector -> attitude (ControlMath::bodyzToAttitude: body z along the thrust, body x from the yaw)
    mc_att_control   quaternion attitude P with the yaw weight (roll/pitch first, then the yaw that is left)
                     -> body-rate setpoint, limited per axis
    mc_rate_control  rate PID (D on the low-passed gyro derivative, I with the 400 deg/s factor and a limit)
                     -> normalized torque, times the airframe's full torque authority -> N m;
                     the yaw torque low-passed (MC_YAW_TQ_CUTOFF)

PX4's velocity gains (MPC_*_VEL_*_ACC) are already physical (m/s^2 per m/s); its rate-loop output is torque
normalized to the actuators' authority, so it becomes N m by multiplying with Airframe.torque_max_roll_N_m
(roll, pitch) and torque_max_yaw_N_m (yaw) -- exactly what PX4's normalized allocation does on our airframe.
Thrust: PX4 scales acceleration to throttle with the hover thrust; here it stays a specific force
[m/s^2] times the believed mass, and MPC_THR_MIN/MAX are fractions of the airframe's maximum thrust.
Not carried over: the hover-thrust estimator, mixer-saturation flags on the rate integrator, the trajectory
generator of PX4's AUTO modes (offboard position setpoints reach mc_pos_control unshaped; so here).

Every line runs on floats (ops=SCALAR) and on (N,) arrays (ops=ARRAY) for the batch engine.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from quadlink.control.px4_attitude import attitude_rate_setpoint, rate_p_gains, rate_pid
from quadlink.control.protocol import OUTPUT_STAGES, BodyWrench, Reference, ThrustAttitude, ThrustRates
from quadlink.core.model import Coefficients, coefficients
from quadlink.core.ops import SCALAR
from quadlink.core.params import Airframe
from quadlink.core.state import StateBatch, VehicleState


@dataclass(frozen=True)
class PIDGains:
    """PX4's default gains and limits (parameter name in each comment), physical units in the field names."""
    pos_p_xy_1_s: float = 0.95              # MPC_XY_P          velocity [m/s] per position error [m]
    pos_p_z_1_s: float = 1.0                # MPC_Z_P
    vel_p_xy_1_s: float = 1.8               # MPC_XY_VEL_P_ACC  acceleration [m/s^2] per velocity error [m/s]
    vel_i_xy_1_s2: float = 0.4              # MPC_XY_VEL_I_ACC  [m/s^2] per velocity-error integral [m]
    vel_d_xy_ratio: float = 0.2             # MPC_XY_VEL_D_ACC  [m/s^2] per [m/s^2] of velocity derivative
    vel_p_z_1_s: float = 4.0                # MPC_Z_VEL_P_ACC
    vel_i_z_1_s2: float = 2.0               # MPC_Z_VEL_I_ACC
    vel_d_z_ratio: float = 0.0              # MPC_Z_VEL_D_ACC
    vel_deriv_cutoff_hz: float = 5.0        # MPC_VELD_LP       low-pass of the velocity derivative
    vel_max_xy_m_s: float = 12.0            # MPC_XY_VEL_MAX
    vel_max_up_m_s: float = 3.0             # MPC_Z_VEL_MAX_UP
    vel_max_down_m_s: float = 1.5           # MPC_Z_VEL_MAX_DN
    tilt_max_deg: float = 45.0              # MPC_TILTMAX_AIR
    thrust_min_fraction: float = 0.12       # MPC_THR_MIN       of the airframe's maximum thrust
    thrust_max_fraction: float = 1.0        # MPC_THR_MAX
    thrust_xy_margin_fraction: float = 0.3  # MPC_THR_XY_MARG   horizontal thrust kept when z saturates
    att_p_roll_1_s: float = 6.5             # MC_ROLL_P         body rate [rad/s] per attitude error [rad]
    att_p_pitch_1_s: float = 6.5            # MC_PITCH_P
    att_p_yaw_1_s: float = 2.8              # MC_YAW_P
    yaw_weight: float = 0.4                 # MC_YAW_WEIGHT     [0, 1]
    rate_max_roll_deg_s: float = 220.0      # MC_ROLLRATE_MAX
    rate_max_pitch_deg_s: float = 220.0     # MC_PITCHRATE_MAX
    rate_max_yaw_deg_s: float = 200.0       # MC_YAWRATE_MAX
    rate_p_roll_s: float = 0.15             # MC_ROLLRATE_P     normalized torque per rad/s
    rate_i_roll: float = 0.2                # MC_ROLLRATE_I     normalized torque per rad
    rate_d_roll_s2: float = 0.003           # MC_ROLLRATE_D     normalized torque per rad/s^2
    rate_int_lim_roll: float = 0.3          # MC_RR_INT_LIM     normalized torque
    rate_p_pitch_s: float = 0.15            # MC_PITCHRATE_P
    rate_i_pitch: float = 0.2               # MC_PITCHRATE_I
    rate_d_pitch_s2: float = 0.003          # MC_PITCHRATE_D
    rate_int_lim_pitch: float = 0.3         # MC_PR_INT_LIM
    rate_p_yaw_s: float = 0.2               # MC_YAWRATE_P
    rate_i_yaw: float = 0.1                 # MC_YAWRATE_I
    rate_d_yaw_s2: float = 0.0              # MC_YAWRATE_D
    rate_int_lim_yaw: float = 0.3           # MC_YR_INT_LIM
    rate_k: float = 1.0                     # MC_*RATE_K        scales P, I and D of all three axes
    gyro_deriv_cutoff_hz: float = 30.0      # IMU_DGYRO_CUTOFF  low-pass of the rate derivative (D term)
    yaw_torque_cutoff_hz: float = 2.0       # MC_YAW_TQ_CUTOFF  0 = off

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"PIDGains.{f.name} must be a finite number >= 0, got {v!r}")
        if not 0 < self.tilt_max_deg < 90:
            raise ValueError(f"PIDGains.tilt_max_deg must be in (0, 90), got {self.tilt_max_deg!r}")
        if not self.thrust_min_fraction < self.thrust_max_fraction <= 1.0:
            raise ValueError(f"PIDGains.thrust_max_fraction must be in (thrust_min_fraction, 1], "
                             f"got {self.thrust_max_fraction!r}")
        if not 0 <= self.yaw_weight <= 1:
            raise ValueError(f"PIDGains.yaw_weight must be in [0, 1], got {self.yaw_weight!r}")
        if self.vel_p_xy_1_s <= 0:
            raise ValueError(f"PIDGains.vel_p_xy_1_s must be > 0 (anti-windup gain 2/K), got {self.vel_p_xy_1_s!r}")


def _lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    """First-order low-pass y += alpha (u - y) with cut-off cutoff_hz at step dt; 1 = no filtering."""
    return 1.0 if cutoff_hz <= 0 else dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))


def euler_to_quat(phi, theta, psi, ops=SCALAR):
    """ZYX Euler -> Hamilton quaternion (w, x, y, z), body -> world (floats or arrays)."""
    cr, sr, cp, sp = ops.cos(0.5 * phi), ops.sin(0.5 * phi), ops.cos(0.5 * theta), ops.sin(0.5 * theta)
    cy, sy = ops.cos(0.5 * psi), ops.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


PID_INTERNALS = ("ex_m", "ey_m", "ez_m", "vx_sp_m_s", "vy_sp_m_s", "vz_sp_m_s",
                 "ax_sp_m_s2", "ay_sp_m_s2", "az_sp_m_s2", "ix_m_s2", "iy_m_s2", "iz_m_s2",
                 "phi_ref_rad", "theta_ref_rad", "psi_ref_rad", "p_cmd_rad_s", "q_cmd_rad_s", "r_cmd_rad_s",
                 "x_ref_m", "y_ref_m", "z_ref_m", "U1_N", "U2_N_m", "U3_N_m", "U4_N_m")


class PIDController:
    """PX4-style cascaded PID (mc_pos_control -> mc_att_control -> mc_rate_control) as a Controller."""
    name = "pid"
    internals_names = PID_INTERNALS

    def __init__(self, airframe: Airframe, gains: PIDGains | None = None, rate_hz: float = 250.0, *,
                 output: str = "wrench", ops=SCALAR, coeffs: Coefficients | None = None):
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
        if output not in OUTPUT_STAGES:
            raise ValueError(f"output must be one of {', '.join(OUTPUT_STAGES)}, got {output!r}")
        g = gains if gains is not None else PIDGains()
        if not isinstance(g, PIDGains):
            raise ValueError(f"the pid controller takes PIDGains, got {type(g).__name__}")
        self.gains, self.output, self.rate_hz, self.ops = g, output, float(rate_hz), ops
        self.dt = dt = 1.0 / rate_hz
        c = coeffs if coeffs is not None else coefficients(airframe)
        self.c = c
        self.mass_kg, self.g = c.mass_kg, c.gravity_m_s2
        f_max = 4.0 * c.thrust_coeff_N_s2 * c.omega_max_rad_s * c.omega_max_rad_s / c.mass_kg   # [m/s^2]
        self.f_min, self.f_max = g.thrust_min_fraction * f_max, g.thrust_max_fraction * f_max
        self.f_margin = g.thrust_xy_margin_fraction * f_max
        # the airframe's full torque authority: PX4's normalized torque 1 (as Airframe.torque_max_*)
        bl_w2 = c.thrust_coeff_N_s2 * c.arm_length_m * c.omega_max_rad_s * c.omega_max_rad_s
        self.tau_max = (bl_w2, bl_w2, 2.0 * c.drag_coeff_N_m_s2 * c.omega_max_rad_s * c.omega_max_rad_s)
        self.tilt_max = math.radians(g.tilt_max_deg)
        self.att_p = rate_p_gains(g.att_p_roll_1_s, g.att_p_pitch_1_s, g.att_p_yaw_1_s, g.yaw_weight)
        self.rate_max = tuple(math.radians(v) for v in (g.rate_max_roll_deg_s, g.rate_max_pitch_deg_s,
                                                         g.rate_max_yaw_deg_s))
        k = g.rate_k
        self.rate_p = (k * g.rate_p_roll_s, k * g.rate_p_pitch_s, k * g.rate_p_yaw_s)
        self.rate_i = (k * g.rate_i_roll, k * g.rate_i_pitch, k * g.rate_i_yaw)
        self.rate_d = (k * g.rate_d_roll_s2, k * g.rate_d_pitch_s2, k * g.rate_d_yaw_s2)
        self.rate_int_lim = (g.rate_int_lim_roll, g.rate_int_lim_pitch, g.rate_int_lim_yaw)
        self.rate_ff = (0.0, 0.0, 0.0)           # MC_*RATE_FF (PX4 default 0)
        self.a_veld = _lowpass_alpha(g.vel_deriv_cutoff_hz, dt)
        self.a_gyro = _lowpass_alpha(g.gyro_deriv_cutoff_hz, dt)
        self.a_yawtq = _lowpass_alpha(g.yaw_torque_cutoff_hz, dt)
        self._internals = (0.0,) * len(PID_INTERNALS)
        self._zero = 0.0

    # -- protocol ---------------------------------------------------------------------------------------
    def reset(self, state: VehicleState | StateBatch, reference: Reference) -> None:
        """Integrators and filters at rest; derivative filters start from the current velocity and rates."""
        self.target, self.yaw_target = tuple(reference.position_m), reference.yaw_rad
        z = 0.0 * state.model_view()[0]            # 0.0 or an (N,) array of zeros
        self._zero = z
        self.vel_int = [z, z, z]                   # [m/s^2]
        self.rate_int = [z, z, z]                  # normalized torque
        self.v_prev = tuple(z + v for v in _vel(state))
        self.vdot = [z, z, z]
        self.w_prev = tuple(z + w for w in _rates(state))
        self.wdot = [z, z, z]
        self.yaw_tq = z

    def update(self, state: VehicleState | StateBatch, reference: Reference, t_s: float):
        ops, g, dt = self.ops, self.gains, self.dt
        x = state.model_view()
        pos, vel = (x[8], x[10], x[6]), (x[9], x[11], x[7])
        phi, th, psi = x[0], x[2], x[4]
        rates = (x[1], x[3], x[5])
        # ---- mc_pos_control: position P -> velocity setpoint
        r, vff, aff = reference.position_m, reference.velocity_m_s, reference.acceleration_m_s2
        self.target, self.yaw_target = r, reference.yaw_rad
        e = (r[0] - pos[0], r[1] - pos[1], r[2] - pos[2])
        v0 = (g.pos_p_xy_1_s * e[0], g.pos_p_xy_1_s * e[1])
        vx_sp, vy_sp = _constrain_xy(v0, (vff[0], vff[1]), g.vel_max_xy_m_s, ops)
        vz_sp = ops.clip(g.pos_p_z_1_s * e[2] + vff[2], -g.vel_max_down_m_s, g.vel_max_up_m_s)
        # ---- velocity PID (D on the low-passed derivative of the measured velocity)
        a = self.a_veld
        vp, vd = self.v_prev, self.vdot
        for i in range(3):
            vd[i] = vd[i] + a * ((vel[i] - vp[i]) / dt - vd[i])
        self.v_prev = vel
        ev = [vx_sp - vel[0], vy_sp - vel[1], vz_sp - vel[2]]
        vi = self.vel_int
        kp = (g.vel_p_xy_1_s, g.vel_p_xy_1_s, g.vel_p_z_1_s)
        kd = (g.vel_d_xy_ratio, g.vel_d_xy_ratio, g.vel_d_z_ratio)
        acc = [aff[i] + kp[i] * ev[i] + vi[i] - kd[i] * vd[i] for i in range(3)]
        # ---- acceleration -> thrust vector (specific force, z up), PX4 _accelerationControl
        gz = self.g
        nx, ny, nz = _normalize3(acc[0], acc[1], gz + 0.0 * acc[2], ops)
        nx, ny, nz = _limit_tilt(nx, ny, nz, self.tilt_max, ops)
        f = ops.maximum((gz + acc[2]) / nz, self.f_min)
        tx, ty, tz = nx * f, ny * f, nz * f
        # vertical anti-windup: stop integrating into a saturated collective
        stop_z = ((tz <= self.f_min) & (ev[2] <= 0.0)) | ((tz >= self.f_max) & (ev[2] >= 0.0)) \
            if ops is not SCALAR else (tz <= self.f_min and ev[2] <= 0.0) or (tz >= self.f_max and ev[2] >= 0.0)
        ev[2] = ops.where(stop_z, 0.0, ev[2])
        # vertical first, keeping a horizontal margin; then what is left for the horizontal
        fmax2 = self.f_max * self.f_max
        txy = ops.sqrt(tx * tx + ty * ty)
        h_alloc = ops.minimum(txy, self.f_margin)
        tz = ops.minimum(tz, ops.sqrt(fmax2 - h_alloc * h_alloc))
        txy_max = ops.sqrt(ops.maximum(fmax2 - tz * tz, 0.0))
        sc = ops.where(txy > txy_max, txy_max / ops.maximum(txy, 1e-12), 1.0)
        tx, ty = tx * sc, ty * sc
        # horizontal tracking anti-windup (Rundqwist): the produced horizontal acceleration is tx, ty
        arw = 2.0 / g.vel_p_xy_1_s
        ev[0] = ev[0] - arw * (acc[0] - tx)
        ev[1] = ev[1] - arw * (acc[1] - ty)
        ki = (g.vel_i_xy_1_s2, g.vel_i_xy_1_s2, g.vel_i_z_1_s2)
        for i in range(3):
            vi[i] = vi[i] + ki[i] * ev[i] * dt
        vi[2] = ops.clip(vi[2], -gz, gz)
        thrust_N = ops.sqrt(tx * tx + ty * ty + tz * tz) * self.mass_kg
        # ---- thrust vector -> attitude setpoint (bodyzToAttitude), in Euler ZYX and as a quaternion
        yaw_sp = reference.yaw_rad + self._zero
        bz = _normalize3(tx, ty, tz, ops)
        cy, sy = ops.cos(yaw_sp), ops.sin(yaw_sp)
        yc_bz = _cross((-sy, cy, 0.0 * cy), bz)                         # y_C x body_z
        bx = _normalize3(yc_bz[0], yc_bz[1], yc_bz[2], ops)
        by = _cross(bz, bx)
        phi_d = ops.atan2(by[2], bz[2])                                # R32, R33
        th_d = ops.asin(ops.clip(-bx[2], -1.0, 1.0))                   # -R31
        psi_d = ops.atan2(bx[1], bx[0])                                # R21, R11
        if self.output == "attitude":
            self._log(e, (vx_sp, vy_sp, vz_sp), acc, (phi_d, th_d, psi_d), (0.0, 0.0, 0.0), r, thrust_N,
                      (0.0, 0.0, 0.0))
            return ThrustAttitude(thrust_N, (phi_d, th_d, psi_d))
        # ---- mc_att_control: quaternion P with yaw weight
        w_sp = self._attitude(euler_to_quat(phi, th, psi, ops), euler_to_quat(phi_d, th_d, psi_d, ops))
        if self.output == "rates":
            self._log(e, (vx_sp, vy_sp, vz_sp), acc, (phi_d, th_d, psi_d), w_sp, r, thrust_N, (0.0, 0.0, 0.0))
            return ThrustRates(thrust_N, w_sp)
        tau = self._rates(rates, w_sp)
        self._log(e, (vx_sp, vy_sp, vz_sp), acc, (phi_d, th_d, psi_d), w_sp, r, thrust_N, tau)
        return BodyWrench(thrust_N, tau)

    def internals(self) -> dict:
        """Position/velocity errors and setpoints, integrators, attitude and rate setpoints, U1..U4 asked for."""
        return dict(zip(PID_INTERNALS, self._internals))

    def internals_values(self) -> tuple:
        return self._internals

    # -- stages -----------------------------------------------------------------------------------------
    def _attitude(self, q, qd):
        """PX4 AttitudeControl::update (quadlink.control.px4_attitude, shared with the vehicle's PX4 loop)."""
        return attitude_rate_setpoint(q, qd, self.att_p, self.gains.yaw_weight, self.rate_max, self.ops)

    def _rates(self, rates, w_sp):
        """PX4 RateControl::update (px4_attitude.rate_pid); D on the low-passed derivative of the rates."""
        ops, dt = self.ops, self.dt
        a = self.a_gyro
        wp, wd = self.w_prev, self.wdot
        for i in range(3):
            wd[i] = wd[i] + a * ((rates[i] - wp[i]) / dt - wd[i])
        u = rate_pid(rates, w_sp, wd, self.rate_int, self.rate_p, self.rate_i, self.rate_d, self.rate_ff,
                     self.rate_int_lim, dt, ops)
        out = [u[i] * self.tau_max[i] for i in range(3)]
        self.w_prev = rates
        self.yaw_tq = self.yaw_tq + self.a_yawtq * (out[2] - self.yaw_tq)
        return (out[0], out[1], self.yaw_tq)

    def _log(self, e, v_sp, acc, att, w_sp, r, thrust_N, tau):
        self._internals = (e[0], e[1], e[2], v_sp[0], v_sp[1], v_sp[2], acc[0], acc[1], acc[2],
                           self.vel_int[0], self.vel_int[1], self.vel_int[2], att[0], att[1], att[2],
                           w_sp[0], w_sp[1], w_sp[2], r[0], r[1], r[2], thrust_N, tau[0], tau[1], tau[2])



# -- vector helpers (floats or arrays) ------------------------------------------------------------------
def _vel(state):
    x = state.model_view()
    return (x[9], x[11], x[7])


def _rates(state):
    x = state.model_view()
    return (x[1], x[3], x[5])


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _normalize3(x, y, z, ops):
    n = ops.maximum(ops.sqrt(x * x + y * y + z * z), 1e-12)
    return x / n, y / n, z / n


def _acos(v, ops):
    return 0.5 * math.pi - ops.asin(v)


def _limit_tilt(nx, ny, nz, tilt_max, ops):
    """ControlMath::limitTilt: rotate the unit vector n towards +z until its angle to +z is <= tilt_max."""
    ang = ops.minimum(_acos(ops.clip(nz, -1.0, 1.0), ops), tilt_max)
    rn = ops.sqrt(nx * nx + ny * ny)                 # the rejection of n from z is (nx, ny, 0)
    safe = rn > 1e-9
    rx = ops.where(safe, nx / ops.maximum(rn, 1e-12), 1.0)
    ry = ops.where(safe, ny / ops.maximum(rn, 1e-12), 0.0)
    s = ops.sin(ang)
    return s * rx, s * ry, ops.cos(ang)


def _constrain_xy(v0, v1, vmax, ops):
    """ControlMath::constrainXY: v0 + v1 limited to |.| <= vmax, keeping v0 (the position term) first."""
    sx, sy = v0[0] + v1[0], v0[1] + v1[1]
    ns = ops.sqrt(sx * sx + sy * sy)
    n0 = ops.sqrt(v0[0] * v0[0] + v0[1] * v0[1])
    n1 = ops.sqrt(v1[0] * v1[0] + v1[1] * v1[1])
    k0 = vmax / ops.maximum(n0, 1e-12)
    k1 = vmax / ops.maximum(n1, 1e-12)
    # general case: v0 + s u1 with |v0 + s u1| = vmax
    ux, uy = v1[0] / ops.maximum(n1, 1e-12), v1[1] / ops.maximum(n1, 1e-12)
    m = ux * v0[0] + uy * v0[1]
    c = n0 * n0 - vmax * vmax
    s = -m + ops.sqrt(ops.maximum(m * m - c, 0.0))
    gx, gy = v0[0] + ux * s, v0[1] + uy * s
    dx, dy = v1[0] - v0[0], v1[1] - v0[1]
    same = ops.sqrt(dx * dx + dy * dy) < 0.001
    ox = ops.where(ns <= vmax, sx, ops.where((n0 >= vmax) | same if ops is not SCALAR else (n0 >= vmax or same),
                                             v0[0] * k0, ops.where(n0 < 0.001, v1[0] * k1, gx)))
    oy = ops.where(ns <= vmax, sy, ops.where((n0 >= vmax) | same if ops is not SCALAR else (n0 >= vmax or same),
                                             v0[1] * k0, ops.where(n0 < 0.001, v1[1] * k1, gy)))
    return ox, oy
