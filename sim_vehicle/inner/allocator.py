"""Torque + collective thrust -> per-rotor thrust demands for our '+' quad, as PX4 and ArduPilot allocate.

Rotor order (quadlink.core.mixer, paper eqs 19-20): 1 front, 2 right, 3 rear, 4 left; rotors 2 and 4 turn so that
speeding them up yaws the body clockwise seen from above (+z FRD). Torques are FRD (roll right, pitch up, yaw
clockwise positive), demands are fractions of one rotor's maximum thrust f_max = b w_max^2 (0..1).

PX4 (control_allocator, ControlAllocationPseudoInverse + SequentialDesaturation, MC_AIRMODE = 0):
  the mix is the pseudo-inverse of the rotor effectiveness, normalised as updateControlAllocationMatrixScale
  does: roll/pitch columns by sqrt(max(|col_roll|^2, |col_pitch|^2) / (n/2)), yaw by its largest entry, thrust
  by the mean thrust-vector norm. For the '+' quad that gives
      roll (0, -1, 0, 1)   pitch (1, 0, -1, 0)   yaw (-1, 1, -1, 1)   thrust (1, 1, 1, 1)
  so a normalized roll/pitch torque of 1 is 2 l f_max [N m] and a yaw torque of 1 is 4 d w_max^2 [N m].
  Desaturation (mixAirmodeDisabled): roll+pitch+thrust, reduce thrust only, then reduce roll, pitch; add yaw,
  reduce yaw (with MINIMUM_YAW_MARGIN 15 % above the top), reduce thrust only. Saturation per axis (the
  torque not achieved) goes back to the rate controller's integrator (RateControl::setSaturationStatus).
ArduPilot (AP_MotorsMatrix, MOTOR_FRAME_PLUS): factors normalised to 0.5 (normalise_rpy_factors):
      roll (0, -0.5, 0, 0.5)   pitch (0.5, 0, -0.5, 0)   yaw (-0.5, 0.5, -0.5, 0.5)
  so roll/pitch 1 is l f_max [N m] and yaw 1 is 2 d w_max^2 [N m]; output_armed_stabilizing mixes
  (yaw headroom MOT_YAW_HEADROOM, rpy scaling, throttle adjustment) and reports limit.roll/pitch/yaw.
"""
from __future__ import annotations

PX4_ROLL = (0.0, -1.0, 0.0, 1.0)
PX4_PITCH = (1.0, 0.0, -1.0, 0.0)
PX4_YAW = (-1.0, 1.0, -1.0, 1.0)
_THRUST_DOWN = (-1.0, -1.0, -1.0, -1.0)     # PX4's thrust-z column (thrust_z = -collective)
MINIMUM_YAW_MARGIN = 0.15                   # ControlAllocationSequentialDesaturation.hpp
AP_ROLL = (0.0, -0.5, 0.0, 0.5)
AP_PITCH = (0.5, 0.0, -0.5, 0.0)
AP_YAW = (-0.5, 0.5, -0.5, 0.5)


def px4_torque_scale(af):
    """Physical torque [N m] of a normalized torque 1 on (roll, pitch, yaw), FRD."""
    f_max = af.thrust_coeff_N_s2 * af.omega_max_rad_s ** 2
    yaw = 4.0 * af.drag_coeff_N_m_s2 * af.omega_max_rad_s ** 2
    return (2.0 * af.arm_length_m * f_max, 2.0 * af.arm_length_m * f_max, yaw)


def ap_torque_scale(af):
    s = px4_torque_scale(af)
    return (0.5 * s[0], 0.5 * s[1], 0.5 * s[2])


def _gain(vec, sp, lo, hi):
    """ControlAllocationSequentialDesaturation::computeDesaturationGain."""
    s0, s1, s2, s3 = sp
    if lo <= s0 <= hi and lo <= s1 <= hi and lo <= s2 <= hi and lo <= s3 <= hi:
        return 0.0                   # nothing saturated (the usual case; NaN fails these and goes below)
    k_min = k_max = 0.0
    for i in range(4):
        d = vec[i]
        if abs(d) < 1e-7:
            continue
        if sp[i] < lo:
            k = (lo - sp[i]) / d
            k_min, k_max = min(k_min, k), max(k_max, k)
        if sp[i] > hi:
            k = (hi - sp[i]) / d
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def _desaturate(sp, vec, increase_only=False, lo=0.0, hi=1.0):
    """desaturateActuators: apply the gain, then half of a second gain (near-symmetric limits)."""
    g = _gain(vec, sp, lo, hi)
    if g == 0.0 or (increase_only and g < 0.0):      # nothing saturated (the usual case): nothing to do
        return
    for i in range(4):
        sp[i] += g * vec[i]
    g = 0.5 * _gain(vec, sp, lo, hi)
    if increase_only and g < 0.0:
        return
    for i in range(4):
        sp[i] += g * vec[i]


_XR0, _XR1, _XR2, _XR3 = PX4_ROLL          # px4_allocate's factors, one name each
_XP0, _XP1, _XP2, _XP3 = PX4_PITCH
_XY0, _XY1, _XY2, _XY3 = PX4_YAW
_YAW_HI = 1.0 + MINIMUM_YAW_MARGIN


def px4_allocate(roll, pitch, yaw, thrust):
    """(demands x4 in [0, 1], saturation_positive x3, saturation_negative x3) for normalized FRD torques and
    collective thrust (0..1). The 4 motors' sums and the saturation flags written out (the same operations as
    loops over PX4_ROLL / PX4_PITCH / PX4_YAW; every controller step of a PX4 flight: 3.0 -> 1.5 us a call)."""
    sp = [thrust + roll * _XR0 + pitch * _XP0, thrust + roll * _XR1 + pitch * _XP1,
          thrust + roll * _XR2 + pitch * _XP2, thrust + roll * _XR3 + pitch * _XP3]
    _desaturate(sp, _THRUST_DOWN, True)
    _desaturate(sp, PX4_ROLL)
    _desaturate(sp, PX4_PITCH)
    sp[0] += yaw * _XY0
    sp[1] += yaw * _XY1
    sp[2] += yaw * _XY2
    sp[3] += yaw * _XY3
    _desaturate(sp, PX4_YAW, hi=_YAW_HI)
    _desaturate(sp, _THRUST_DOWN, True)
    out = [0.0 if not v > 0.0 else 1.0 if v > 1.0 else v for v in sp]
    g0, g1, g2 = px4_achieved(out)
    d0, d1, d2 = roll - g0, pitch - g1, yaw - g2
    return out, (d0 > 1e-6, d1 > 1e-6, d2 > 1e-6), (d0 < -1e-6, d1 < -1e-6, d2 < -1e-6)


def px4_achieved(m):
    """Effectiveness: normalized (roll, pitch, yaw) torques the demands m produce."""
    return (0.5 * (m[3] - m[1]), 0.5 * (m[0] - m[2]), 0.25 * (m[1] + m[3] - m[0] - m[2]))


_R0, _R1, _R2, _R3 = AP_ROLL           # ap_mix's factors, one name each (it is written out over the motors)
_P0, _P1, _P2, _P3 = AP_PITCH
_Y0, _Y1, _Y2, _Y3 = AP_YAW
_AY0, _AY1, _AY2, _AY3 = (abs(f) for f in AP_YAW)


def ap_mix(roll, pitch, yaw, throttle, throttle_avg_max, yaw_headroom):
    """AP_MotorsMatrix::output_armed_stabilizing (no compensation gain, no thrust boost).

    Returns (thrust demands x4 in [0, 1], limit_rpy (roll, pitch, yaw), throttle_upper).
    Written out over the 4 motors (every controller step of an ArduPilot flight, 500 Hz: 5.1 -> 1.8 us a call): the
    same comparisons and float operations as the loop form, min/max as CPython evaluates them (first of equals
    kept; tests/test_inner_ardupilot.py checks it bit for bit against that form, NaN and infinities included)."""
    lim_r = lim_p = lim_y = upper = False
    if throttle <= 0.0:
        throttle = 0.0
    if throttle >= 1.0:
        throttle, upper = 1.0, True
    avg_max = throttle if throttle > throttle_avg_max else throttle_avg_max        # min(max(., .), 1.0)
    if 1.0 < avg_max:
        avg_max = 1.0
    best = avg_max if avg_max < 0.5 else 0.5
    rp0 = roll * _R0 + pitch * _P0
    rp1 = roll * _R1 + pitch * _P1
    rp2 = roll * _R2 + pitch * _P2
    rp3 = roll * _R3 + pitch * _P3
    rp_low = rp0
    if rp1 < rp_low:
        rp_low = rp1
    if rp2 < rp_low:
        rp_low = rp2
    if rp3 < rp_low:
        rp_low = rp3
    rp_high = rp0
    if rp1 > rp_high:
        rp_high = rp1
    if rp2 > rp_high:
        rp_high = rp2
    if rp3 > rp_high:
        rp_high = rp3
    yaw_allowed = 1.0
    for f, af, rp in ((_Y0, _AY0, rp0), (_Y1, _AY1, rp1), (_Y2, _AY2, rp2), (_Y3, _AY3, rp3)):
        t = best + rp
        room = 1.0 - t if f > 0.0 else t
        v = (0.0 if 0.0 > room else room) / af
        if v < yaw_allowed:
            yaw_allowed = v
    if rp_high - rp_low > 1.0 or avg_max < -rp_low:
        lim_r = lim_p = True
    h = yaw_headroom * 0.001
    if h > yaw_allowed:
        yaw_allowed = h
    if abs(yaw) > yaw_allowed:
        m = yaw if yaw < yaw_allowed else yaw_allowed
        yaw = m if m > -yaw_allowed else -yaw_allowed
        lim_y = True
    r0 = rp0 + yaw * _Y0
    r1 = rp1 + yaw * _Y1
    r2 = rp2 + yaw * _Y2
    r3 = rp3 + yaw * _Y3
    lo = hi = r0
    for v in (r1, r2, r3):
        if v < lo:
            lo = v
    for v in (r1, r2, r3):
        if v > hi:
            hi = v
    scale = 1.0
    if hi - lo > 1.0:
        scale = 1.0 / (hi - lo)
    if avg_max + lo < 0.0:
        v = -avg_max / lo
        if v < scale:
            scale = v
    hi, lo = hi * scale, lo * scale
    best = -lo
    adj = throttle - best
    if scale < 1.0:
        lim_r = lim_p = lim_y = True
        upper = upper or adj > 0.0
        adj = 0.0
    elif adj < 0.0:
        adj = 0.0
    elif adj > 1.0 - (best + hi):
        adj = 1.0 - (best + hi)
        upper = True
    base = best + adj
    out = []
    for v in (r0, r1, r2, r3):
        x = base + scale * v
        if 0.0 > x:
            x = 0.0
        if 1.0 < x:
            x = 1.0
        out.append(x)
    return out, (lim_r, lim_p, lim_y), upper
