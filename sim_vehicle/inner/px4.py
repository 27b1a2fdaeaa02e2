"""PX4's multicopter inner loop: AttitudeControl -> RateControl -> control allocator -> THR_MDL_FAC -> motors.

The attitude and rate laws are quadlink.control.px4_attitude (one implementation, also the PID baseline's
stages); AttitudeControl / RateControl here hold their gains, integral and saturation flags.

Algorithms (PX4-Autopilot, read for this; no code carried over):
- AttitudeControl::update (src/modules/mc_att_control/AttitudeControl): reduced attitude first (the shortest
  rotation of the body z axis onto the desired one), then the yaw part of the remaining rotation scaled by
  MC_YAW_WEIGHT; error e = 2 sign(qe_w) qe_vec of qe = q^-1 qd; rate setpoint = P .* e with P = (MC_ROLL_P,
  MC_PITCH_P, MC_YAW_P / MC_YAW_WEIGHT) (setProportionalGain compensates the weight), clipped to
  MC_*RATE_MAX. This is the v1.14-v1.16 form (q_ref = qd); PX4 main's optional reference model is not modelled.
- RateControl::update (src/lib/rate_control/rate_control.cpp): torque = P e + I_int - D .* angular_accel
  (D on the measurement) + FF .* rate_sp, gains multiplied by MC_*RATE_K (MulticopterRateControl); the integral
  grows with i_factor = max(0, 1 - (e / 400 deg/s)^2), stops in a direction the allocator reports saturated,
  is clipped to MC_*_INT_LIM and frozen while landed. The yaw torque is low-passed at MC_YAW_TQ_CUTOFF.
- Gyro low-pass IMU_GYRO_CUTOFF, angular acceleration = derivative of the gyro low-passed at IMU_DGYRO_CUTOFF
  (PX4 uses biquads; first-order filters here).
- Allocation: sim_vehicle.inner.allocator.px4_allocate; output u = THR_MDL_FAC inverse of each thrust demand
  (mixer_module); the ESC + motor: sim_vehicle.inner.motors.PlantMotors.
"""
from __future__ import annotations

import math

from quadlink.control.px4_attitude import attitude_rate_setpoint, rate_p_gains, rate_pid

from sim_vehicle.inner.allocator import px4_allocate
from sim_vehicle.inner.filters import LowPass3, lpf_alpha
from sim_vehicle.inner.motors import quadratic_thrust_inverse


def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


class AttitudeControl:
    """AttitudeControl with its gains; the law is quadlink.control.px4_attitude (shared with the PID baseline)."""

    def __init__(self, p_gain=(6.5, 6.5, 2.8), yaw_weight=0.4, rate_limit_rad_s=(3.84, 3.84, 3.49)):
        self.set_gains(p_gain, yaw_weight, rate_limit_rad_s)

    def set_gains(self, p_gain, yaw_weight, rate_limit_rad_s):
        self.yaw_w = _clip(yaw_weight, 0.0, 1.0)
        self.kp = rate_p_gains(*p_gain, self.yaw_w)   # setProportionalGain: compensate the yaw weight's rescaling
        self.rate_limit = tuple(rate_limit_rad_s)

    def update(self, q, qd, yawspeed_ff=0.0):
        """Body-rate setpoint (FRD) [rad/s] from attitude q and setpoint qd (both body -> NED)."""
        return attitude_rate_setpoint(q, qd, self.kp, self.yaw_w, self.rate_limit,
                                      yawspeed_ff=yawspeed_ff if yawspeed_ff else None)


class RateControl:
    """RateControl with its gains, integral and saturation flags; the law is quadlink.control.px4_attitude."""

    def __init__(self):
        self.set_gains((0.15, 0.15, 0.2), (0.2, 0.2, 0.1), (0.003, 0.003, 0.0), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0),
                       (0.3, 0.3, 0.3))
        self.reset()

    def set_gains(self, p, i, d, ff, k, int_lim):
        self.kp = tuple(p[a] * k[a] for a in range(3))
        self.ki = tuple(i[a] * k[a] for a in range(3))
        self.kd = tuple(d[a] * k[a] for a in range(3))
        self.kff = tuple(ff)
        self.int_lim = tuple(int_lim)

    def reset(self):
        self.integral = [0.0, 0.0, 0.0]
        self.sat_pos = self.sat_neg = (False, False, False)

    def set_saturation(self, pos, neg):
        self.sat_pos, self.sat_neg = pos, neg

    def update(self, rate, rate_sp, angular_accel, dt, landed):
        return rate_pid(rate, rate_sp, angular_accel, self.integral, self.kp, self.ki, self.kd, self.kff,
                        self.int_lim, dt, sat_pos=self.sat_pos, sat_neg=self.sat_neg, landed=landed)


class PX4Inner:
    """The chain, one step per physics step. Gains are read from the parameter table by configure()."""

    name = "px4"
    armed_idle_output: float | None = None      # no idle-spin parameter modelled: the vehicle's own idle speed

    def __init__(self, dt_s: float):
        self.dt = dt_s
        self.att = AttitudeControl()
        self.rate = RateControl()
        self.gyro_lpf = LowPass3(40.0, dt_s)
        self.accel_lpf = LowPass3(30.0, dt_s)
        self.yaw_alpha = lpf_alpha(2.0, dt_s)
        self.thr_mdl_fac = 0.0
        self._prev_gyro = (0.0, 0.0, 0.0)
        self._yaw_tq = 0.0
        self.last_rate_sp = (0.0, 0.0, 0.0)
        self.last_torque = (0.0, 0.0, 0.0)

    def configure(self, g) -> None:
        """g(key) -> value of the parameter sim_vehicle.inner.params key (the autopilot's own units)."""
        rad = math.radians
        self.att.set_gains((g("mc_roll_p"), g("mc_pitch_p"), g("mc_yaw_p")), g("mc_yaw_weight"),
                           (rad(g("mc_rollrate_max")), rad(g("mc_pitchrate_max")), rad(g("mc_yawrate_max"))))
        ax = ("mc_rollrate", "mc_pitchrate", "mc_yawrate")

        def per_axis(s):
            return tuple(g(f"{a}_{s}") for a in ax)

        self.rate.set_gains(per_axis("p"), per_axis("i"), per_axis("d"), per_axis("ff"), per_axis("k"),
                            (g("mc_rr_int_lim"), g("mc_pr_int_lim"), g("mc_yr_int_lim")))
        self.gyro_lpf.alpha = lpf_alpha(g("imu_gyro_cutoff"), self.dt)
        self.accel_lpf.alpha = lpf_alpha(g("imu_dgyro_cutoff"), self.dt)
        self.yaw_alpha = lpf_alpha(g("mc_yaw_tq_cutoff"), self.dt)
        self.thr_mdl_fac = g("thr_mdl_fac")

    def output_chain(self, thrust: float) -> float:
        """Collective thrust demand -> ESC command with zero torque (for the hover throttle)."""
        return quadratic_thrust_inverse(thrust, self.thr_mdl_fac)

    def start(self, q, gyro) -> None:
        self.rate.reset()
        self.gyro_lpf.reset(gyro)
        self.accel_lpf.reset((0.0, 0.0, 0.0))
        self._prev_gyro = tuple(gyro)
        self._yaw_tq = 0.0

    def step(self, q, gyro_raw, target, thrust, landed):
        """One control step: attitude (q, NED) and raw gyro (FRD) in, ESC commands x4 out.

        target: ("attitude", qd) or ("rates", rates_frd); thrust: collective demand 0..1."""
        dt = self.dt
        gyro = self.gyro_lpf.update(gyro_raw)
        pg = self._prev_gyro
        accel = self.accel_lpf.update(tuple((gyro_raw[a] - pg[a]) / dt for a in range(3)))
        self._prev_gyro = tuple(gyro_raw)
        kind, value = target
        rate_sp = self.att.update(q, value) if kind == "attitude" else tuple(value)
        tq = self.rate.update(gyro, rate_sp, accel, dt, landed)
        self._yaw_tq += self.yaw_alpha * (tq[2] - self._yaw_tq)
        tq = (tq[0], tq[1], self._yaw_tq)
        demands, pos, neg = px4_allocate(tq[0], tq[1], tq[2], thrust)
        self.rate.set_saturation(pos, neg)
        self.last_rate_sp, self.last_torque = rate_sp, tq
        fac = self.thr_mdl_fac
        return [quadratic_thrust_inverse(m, fac) for m in demands]
