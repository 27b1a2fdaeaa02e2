"""ArduPilot's multicopter inner loop: AC_AttitudeControl(_Multi) -> AC_PID rate loops -> AP_MotorsMatrix.

Algorithms (ArduPilot libraries/AC_AttitudeControl, AC_PID, AP_Math/control.cpp, AP_Motors; read for this, no
code carried over):
- input_quaternion (attitude targets): the attitude target moves towards the desired attitude with
  input_shaping_angle per axis: desired rate = sqrt_controller(error, 1 / ATC_INPUT_TC, ATC_ACCEL_x_MAX),
  limited to ATC_RATE_x_MAX (0 = no limit), then slewed at ATC_ACCEL_x_MAX; the target integrates that rate.
  input_rate_bf_roll_pitch_yaw (rate targets): the target rate slews at ATC_ACCEL_x_MAX and the target
  attitude integrates it (ArduPilot's rate input is an attitude-holding rate loop). ATC_RATE_FF_ENAB = 0 jumps
  the target to the input instead.
- attitude_controller_run_quat: thrust-vector error first (thrust_vector_rotation_angles), heading after; the
  yaw error is limited to the error whose rate demand saturates the yaw output at zero yaw rate (heading_error_max:
  AC_AttitudeControl::thrust_heading_rotation_angles, ArduPilot 4.5: min(inv_sqrt_controller(1 / ATC_RAT_YAW_P,
  ATC_ANG_YAW_P, clip(ATC_ACCEL_Y_MAX / 2, 10, 120 deg/s^2)), AC_ATTITUDE_YAW_MAX_ERROR_ANGLE 45 deg), and the
  target is moved to that error from the body; rate demand =
  sqrt_controller(error, ATC_ANG_xxx_P, clip(ATC_ACCEL_x_MAX / 2, 40 (10 yaw), 720 (120 yaw) deg/s^2)) plus the
  target's rate fed forward, faded out between 30 and 60 deg of thrust error.
- AC_PID::update_all per axis: target low-pass FLTT, error low-pass FLTE, derivative of the filtered error
  low-passed at FLTD; P + I + D + FF * target; the integrator only moves towards zero while the motors report
  that axis limited, clipped to IMAX (frozen here while landed).
- Throttle: ATC_ANGLE_BOOST divides the thrust by cos(lean) (inverted factor clip(10 cos, 0, 1)); the mix
  throttle_avg_max = max(t, t (1 - mix) + MOT_THST_HOVER mix) with mix = ATC_THR_MIX_MAX in the air.
- Motors: sim_vehicle.inner.allocator.ap_mix, then thrust_to_actuator (MOT_THST_EXPO, MOT_SPIN_MIN/MAX).
"""
from __future__ import annotations

import math

from sim_vehicle.inner import quat
from sim_vehicle.inner.allocator import ap_mix
from sim_vehicle.inner.motors import ap_thrust_to_actuator

RP_CTRL_MIN, RP_CTRL_MAX = math.radians(40.0), math.radians(720.0)
Y_CTRL_MIN, Y_CTRL_MAX = math.radians(10.0), math.radians(120.0)
THRUST_ERROR_ANGLE = math.radians(30.0)
YAW_MAX_ERROR_ANGLE = math.radians(45.0)      # AC_ATTITUDE_YAW_MAX_ERROR_ANGLE


def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


def sqrt_controller(error, p, second_ord_lim, dt):
    """AP_Math sqrt_controller: linear (p) near zero, sqrt beyond; continuous in value and slope at the joint."""
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error) if error else 0.0
    else:
        linear_dist = second_ord_lim / (p * p)
        if error > linear_dist:
            rate = math.sqrt(2.0 * second_ord_lim * (error - 0.5 * linear_dist))
        elif error < -linear_dist:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - 0.5 * linear_dist))
        else:
            rate = error * p
    if dt > 0.0:                       # never overshoot the error in one step
        lim = abs(error) / dt
        rate = _clip(rate, -lim, lim)
    return rate


def inv_sqrt_controller(output, p, d_max):
    """AP_Math inv_sqrt_controller: the error at which sqrt_controller(error, p, d_max) returns `output`."""
    if d_max > 0.0 and p == 0.0:
        return output * output / (2.0 * d_max)
    if d_max <= 0.0:
        return output / p if p != 0.0 else 0.0
    if abs(output) < d_max / p:                     # the linear region
        return output / p
    stop = 0.5 * d_max / (p * p) + output * output / (2.0 * d_max)
    return stop if output > 0.0 else -stop


def heading_error_max(rate_yaw_p, ang_yaw_p, accel_y_max_rad_s2):
    """The largest heading error AC_AttitudeControl keeps between its attitude target and the body
    (thrust_heading_rotation_angles): the error whose sqrt-controller rate demand, at ATC_ANG_YAW_P with half of
    ATC_ACCEL_Y_MAX (clipped to 10..120 deg/s^2), is the rate error 1 / ATC_RAT_YAW_P that saturates the yaw
    output, at most 45 deg; None (no limit) when ATC_RAT_YAW_P or ATC_ANG_YAW_P is 0."""
    if rate_yaw_p == 0.0 or ang_yaw_p == 0.0:
        return None
    accel = _clip(accel_y_max_rad_s2 / 2.0, Y_CTRL_MIN, Y_CTRL_MAX)
    return min(inv_sqrt_controller(1.0 / rate_yaw_p, ang_yaw_p, accel), YAW_MAX_ERROR_ANGLE)


def input_shaping_ang_vel(target_ang_vel, desired_ang_vel, accel_max, dt, input_tc=0.0):
    if input_tc > 0.0:
        accel = sqrt_controller(desired_ang_vel - target_ang_vel, 1.0 / max(input_tc, 0.01), 0.0, dt)
        desired_ang_vel = target_ang_vel + accel * dt
    if accel_max > 0.0:
        d = accel_max * dt
        return _clip(desired_ang_vel, target_ang_vel - d, target_ang_vel + d)
    return desired_ang_vel


def input_shaping_angle(error_angle, input_tc, accel_max, target_ang_vel, desired_ang_vel, max_ang_vel, dt):
    desired_ang_vel += sqrt_controller(error_angle, 1.0 / max(input_tc, 0.01), accel_max, dt)
    if max_ang_vel > 0.0:
        desired_ang_vel = _clip(desired_ang_vel, -max_ang_vel, max_ang_vel)
    return input_shaping_ang_vel(target_ang_vel, desired_ang_vel, accel_max, dt, 0.0)


def _alpha(cutoff_hz, dt):
    """AP's calc_lowpass_alpha_dt: dt / (dt + 1 / (2 pi fc)); fc <= 0 -> 1 (no filter)."""
    if cutoff_hz <= 0.0 or dt <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


class ACPID:
    def __init__(self, p, i, d, ff, imax, fltt, flte, fltd):
        self.set(p, i, d, ff, imax, fltt, flte, fltd)
        self.reset()

    def set(self, p, i, d, ff, imax, fltt, flte, fltd):
        self.kp, self.ki, self.kd, self.kff, self.imax = p, i, d, ff, imax
        self.fltt, self.flte, self.fltd = fltt, flte, fltd

    def reset(self):
        self.integrator = 0.0
        self._reset_filter = True
        self.target = self.error = self.derivative = 0.0

    def update_all(self, target, measurement, dt, limit, freeze_i=False):
        if not (math.isfinite(target) and math.isfinite(measurement)):
            return 0.0
        if self._reset_filter:
            self._reset_filter = False
            self.target, self.error, self.derivative = target, target - measurement, 0.0
        else:
            last = self.error
            self.target += _alpha(self.fltt, dt) * (target - self.target)
            self.error += _alpha(self.flte, dt) * ((self.target - measurement) - self.error)
            if dt > 0.0:
                self.derivative += _alpha(self.fltd, dt) * ((self.error - last) / dt - self.derivative)
        if self.ki != 0.0 and dt > 0.0:
            if not freeze_i and (not limit or (self.integrator > 0.0 > self.error)
                                 or (self.integrator < 0.0 < self.error)):
                self.integrator = _clip(self.integrator + self.error * self.ki * dt, -self.imax, self.imax)
        else:
            self.integrator = 0.0
        return self.kp * self.error + self.integrator + self.kd * self.derivative + self.kff * self.target


def thrust_vector_rotation_angles(att_target, att_body):
    """(attitude error (x, y from the thrust vector, z heading), thrust_vector_correction quat, thrust angle,
    thrust error angle)."""
    up = (0.0, 0.0, -1.0)
    t_target = quat.rotate(att_target, up)
    t_body = quat.rotate(att_body, up)
    thrust_angle = math.acos(_clip(-t_body[2], -1.0, 1.0))
    cross = (t_body[1] * t_target[2] - t_body[2] * t_target[1], t_body[2] * t_target[0] - t_body[0] * t_target[2],
             t_body[0] * t_target[1] - t_body[1] * t_target[0])
    err_angle = math.acos(_clip(sum(t_body[i] * t_target[i] for i in range(3)), -1.0, 1.0))
    n = math.sqrt(sum(c * c for c in cross))
    axis = up if (n == 0.0 or err_angle == 0.0) else (cross[0] / n, cross[1] / n, cross[2] / n)
    axis = quat.rotate(quat.conj(att_body), axis)
    corr = quat.from_rotation_vector((axis[0] * err_angle, axis[1] * err_angle, axis[2] * err_angle))
    rot = quat.to_rotation_vector(corr)
    heading = quat.mul(quat.mul(quat.conj(corr), quat.conj(att_body)), att_target)
    return (rot[0], rot[1], quat.to_rotation_vector(heading)[2]), corr, thrust_angle, err_angle


AXES = ("rll", "pit", "yaw")


class ArduPilotInner:
    """The chain, one step per physics step (ArduCopter runs it at SCHED_LOOP_RATE 400 Hz; here 1 kHz)."""

    name = "ardupilot"

    def __init__(self, dt_s: float):
        self.dt = dt_s
        self.pids = [ACPID(0.135, 0.135, 0.0036, 0.0, 0.5, 20.0, 0.0, 20.0),
                     ACPID(0.135, 0.135, 0.0036, 0.0, 0.5, 20.0, 0.0, 20.0),
                     ACPID(0.18, 0.018, 0.0, 0.0, 0.5, 20.0, 2.5, 0.0)]
        self.input_tc = 0.15
        self.accel_max = tuple(math.radians(v / 100.0) for v in (110000.0, 110000.0, 27000.0))
        self.ang_p = (4.5, 4.5, 4.5)
        self.rate_max = (0.0, 0.0, 0.0)
        self.ff_enabled = True
        self.angle_boost = True
        self.thr_mix_max, self.thr_mix_min = 0.5, 0.1
        self.expo, self.spin_min, self.spin_max, self.spin_arm = 0.65, 0.15, 0.95, 0.10
        self.yaw_headroom = 200.0
        self.gyro_alpha = _alpha(20.0, dt_s)
        self.hover = 0.5
        self.limit = (False, False, False)
        self.last_rate_sp = self.last_torque = (0.0, 0.0, 0.0)
        self.start((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def configure(self, g) -> None:
        """g(key) -> value of the parameter sim_vehicle.inner.params key (ArduPilot's own units)."""
        self.input_tc = g("atc_input_tc")
        self.accel_max = tuple(math.radians(g(f"atc_accel_{a}_max") / 100.0) for a in ("r", "p", "y"))
        self.ang_p = tuple(g(f"atc_ang_{a}_p") for a in AXES)
        self.rate_max = tuple(math.radians(g(f"atc_rate_{a}_max")) for a in ("r", "p", "y"))
        self.ff_enabled = g("atc_rate_ff_enab") >= 0.5
        for pid, a in zip(self.pids, AXES):
            pid.set(*(g(f"atc_rat_{a}_{s}") for s in ("p", "i", "d", "ff", "imax", "fltt", "flte", "fltd")))
        self.angle_boost = g("atc_angle_boost") >= 0.5
        self.thr_mix_max, self.thr_mix_min = g("atc_thr_mix_max"), g("atc_thr_mix_min")
        self.expo, self.spin_min, self.spin_max = g("mot_thst_expo"), g("mot_spin_min"), g("mot_spin_max")
        self.spin_arm = g("mot_spin_arm")
        self.yaw_headroom = g("mot_yaw_headroom")
        self.gyro_alpha = _alpha(g("ins_gyro_filter"), self.dt)

    def output_chain(self, thrust: float) -> float:
        return ap_thrust_to_actuator(thrust, self.expo, self.spin_min, self.spin_max)

    @property
    def armed_idle_output(self) -> float:
        """Actuator output of armed motors on the ground: MOT_SPIN_ARM (AP_MotorsMulticopter spins them there)."""
        return self.spin_arm

    def start(self, q, gyro) -> None:
        """relax_attitude_controllers: target = current attitude and rates, PIDs reset."""
        self.att_target = tuple(q)
        self.ang_vel_target = list(gyro)
        self.gyro = list(gyro)
        for pid in self.pids:
            pid.reset()
        self.limit = (False, False, False)
        self.thrust_angle = 0.0

    def _run_quat(self, q, gyro):
        err, corr, self.thrust_angle, thrust_err = thrust_vector_rotation_angles(self.att_target, q)
        lim = heading_error_max(self.pids[2].kp, self.ang_p[2], self.accel_max[2])
        if lim is not None and abs(err[2]) > lim:
            ez = _clip(err[2], -lim, lim)
            err = (err[0], err[1], ez)
            self.att_target = quat.normalize(quat.mul(quat.mul(q, corr), quat.from_rotation_vector((0.0, 0.0, ez))))
        lims = ((RP_CTRL_MIN, RP_CTRL_MAX), (RP_CTRL_MIN, RP_CTRL_MAX), (Y_CTRL_MIN, Y_CTRL_MAX))
        rate = []
        for a in range(3):
            acc = self.accel_max[a]
            if acc > 0.0:
                rate.append(sqrt_controller(err[a], self.ang_p[a], _clip(acc / 2.0, *lims[a]), self.dt))
            else:
                rate.append(self.ang_p[a] * err[a])
            if self.rate_max[a] > 0.0:
                rate[a] = _clip(rate[a], -self.rate_max[a], self.rate_max[a])
        ff = quat.rotate(quat.mul(quat.conj(q), self.att_target), self.ang_vel_target)
        if thrust_err > 2.0 * THRUST_ERROR_ANGLE:
            rate[2] = gyro[2]
        elif thrust_err > THRUST_ERROR_ANGLE:
            s = 1.0 - (thrust_err - THRUST_ERROR_ANGLE) / THRUST_ERROR_ANGLE
            rate[0] += ff[0] * s
            rate[1] += ff[1] * s
            rate[2] = gyro[2] * (1.0 - s) + (rate[2] + ff[2]) * s
        else:
            rate = [rate[a] + ff[a] for a in range(3)]
        return rate

    def step(self, q, gyro_raw, target, thrust, landed):
        """One control step: attitude (q, NED) and raw gyro (FRD) in, ESC commands x4 out."""
        dt = self.dt
        g = self.gyro
        for a in range(3):
            g[a] += self.gyro_alpha * (gyro_raw[a] - g[a])
        # update_attitude_target: integrate the target by its body rate
        avt = self.ang_vel_target
        self.att_target = quat.normalize(quat.mul(self.att_target, quat.from_rotation_vector(
            (avt[0] * dt, avt[1] * dt, avt[2] * dt))))
        kind, value = target
        if kind == "attitude":
            if self.ff_enabled:
                e = quat.to_rotation_vector(quat.mul(quat.conj(self.att_target), value))
                for a in range(3):
                    avt[a] = input_shaping_angle(e[a], self.input_tc, self.accel_max[a], avt[a], 0.0,
                                                 self.rate_max[a], dt)
            else:
                self.att_target, self.ang_vel_target = tuple(value), [0.0, 0.0, 0.0]
        else:
            for a in range(3):
                avt[a] = (input_shaping_ang_vel(avt[a], value[a], self.accel_max[a], dt) if self.ff_enabled
                          else value[a])
        rate_sp = self._run_quat(q, g)
        rpy = [self.pids[a].update_all(rate_sp[a], g[a], dt, self.limit[a], landed) for a in range(3)]
        throttle_in = thrust
        if self.angle_boost:
            cos_tilt = math.cos(self.thrust_angle)
            throttle = thrust * _clip(10.0 * cos_tilt, 0.0, 1.0) / _clip(cos_tilt, 0.1, 1.0)
        else:
            throttle = thrust
        mix = self.thr_mix_min if landed else self.thr_mix_max
        t_in = _clip(max(throttle, throttle_in), 0.0, 1.0)
        avg_max = max(t_in, t_in * max(0.0, 1.0 - mix) + self.hover * mix)
        demands, self.limit, _upper = ap_mix(rpy[0], rpy[1], rpy[2], throttle, avg_max, self.yaw_headroom)
        self.last_rate_sp = tuple(rate_sp)
        self.last_torque = tuple(rpy)
        return [ap_thrust_to_actuator(m, self.expo, self.spin_min, self.spin_max) for m in demands]
