"""The inner loops' parameters: the autopilots' names, shipped defaults, ranges and units.

Rows: (key, PX4 name, ArduPilot name, integer?, default, min, max, unit, meaning). Values are kept in the
autopilot's own units (deg/s, cdeg/s/s, Hz, PWM), as a ground station shows them; the inner loops convert.
Defaults are the autopilots' shipped defaults (PX4 mc_att_control_params.c / mc_rate_control_params.c /
module.yaml, ArduPilot AC_AttitudeControl(_Multi).h/.cpp, AP_MotorsMulticopter.cpp, AP_InertialSensor);
ranges are theirs where they give one, else a sane bound. AIRFRAME_VALUES holds what an integrator sets for an
airframe on top of them (as PX4 airframe files and ArduPilot .parm files do), with the reason.
"""
from __future__ import annotations

PX4_ROWS = [
    ("mc_roll_p", "MC_ROLL_P", 0, 6.5, 0.0, 12.0, "1/s", "roll attitude P: rate [rad/s] per rad of error"),
    ("mc_pitch_p", "MC_PITCH_P", 0, 6.5, 0.0, 12.0, "1/s", "pitch attitude P"),
    ("mc_yaw_p", "MC_YAW_P", 0, 2.8, 0.0, 5.0, "1/s", "yaw attitude P"),
    ("mc_yaw_weight", "MC_YAW_WEIGHT", 0, 0.4, 0.0, 1.0, "", "yaw priority against roll/pitch (reduced attitude)"),
    ("mc_rollrate_max", "MC_ROLLRATE_MAX", 0, 220.0, 0.0, 1800.0, "deg/s", "roll rate setpoint limit"),
    ("mc_pitchrate_max", "MC_PITCHRATE_MAX", 0, 220.0, 0.0, 1800.0, "deg/s", "pitch rate setpoint limit"),
    ("mc_yawrate_max", "MC_YAWRATE_MAX", 0, 200.0, 0.0, 1800.0, "deg/s", "yaw rate setpoint limit"),
    ("mc_rollrate_p", "MC_ROLLRATE_P", 0, 0.15, 0.01, 0.5, "1/(rad/s)", "roll rate P (normalized torque)"),
    ("mc_rollrate_i", "MC_ROLLRATE_I", 0, 0.2, 0.0, 10.0, "1/rad", "roll rate I"),
    ("mc_rr_int_lim", "MC_RR_INT_LIM", 0, 0.3, 0.0, 1.0, "", "roll rate integrator limit"),
    ("mc_rollrate_d", "MC_ROLLRATE_D", 0, 0.003, 0.0, 0.01, "s/rad", "roll rate D (on measured acceleration)"),
    ("mc_rollrate_ff", "MC_ROLLRATE_FF", 0, 0.0, 0.0, 1.0, "1/(rad/s)", "roll rate feed-forward"),
    ("mc_rollrate_k", "MC_ROLLRATE_K", 0, 1.0, 0.01, 5.0, "", "roll rate global gain (scales P, I, D)"),
    ("mc_pitchrate_p", "MC_PITCHRATE_P", 0, 0.15, 0.01, 0.6, "1/(rad/s)", "pitch rate P"),
    ("mc_pitchrate_i", "MC_PITCHRATE_I", 0, 0.2, 0.0, 10.0, "1/rad", "pitch rate I"),
    ("mc_pr_int_lim", "MC_PR_INT_LIM", 0, 0.3, 0.0, 1.0, "", "pitch rate integrator limit"),
    ("mc_pitchrate_d", "MC_PITCHRATE_D", 0, 0.003, 0.0, 0.05, "s/rad", "pitch rate D"),
    ("mc_pitchrate_ff", "MC_PITCHRATE_FF", 0, 0.0, 0.0, 1.0, "1/(rad/s)", "pitch rate feed-forward"),
    ("mc_pitchrate_k", "MC_PITCHRATE_K", 0, 1.0, 0.01, 5.0, "", "pitch rate global gain"),
    ("mc_yawrate_p", "MC_YAWRATE_P", 0, 0.2, 0.0, 0.6, "1/(rad/s)", "yaw rate P"),
    ("mc_yawrate_i", "MC_YAWRATE_I", 0, 0.1, 0.0, 10.0, "1/rad", "yaw rate I"),
    ("mc_yr_int_lim", "MC_YR_INT_LIM", 0, 0.3, 0.0, 1.0, "", "yaw rate integrator limit"),
    ("mc_yawrate_d", "MC_YAWRATE_D", 0, 0.0, 0.0, 0.05, "s/rad", "yaw rate D"),
    ("mc_yawrate_ff", "MC_YAWRATE_FF", 0, 0.0, 0.0, 1.0, "1/(rad/s)", "yaw rate feed-forward"),
    ("mc_yawrate_k", "MC_YAWRATE_K", 0, 1.0, 0.01, 5.0, "", "yaw rate global gain"),
    ("mc_yaw_tq_cutoff", "MC_YAW_TQ_CUTOFF", 0, 2.0, 0.0, 10.0, "Hz", "yaw torque low-pass (0 = off)"),
    ("imu_gyro_cutoff", "IMU_GYRO_CUTOFF", 0, 40.0, 0.0, 1000.0, "Hz", "gyro low-pass (0 = off)"),
    ("imu_dgyro_cutoff", "IMU_DGYRO_CUTOFF", 0, 30.0, 0.0, 1000.0, "Hz", "angular-acceleration low-pass (D term)"),
    ("thr_mdl_fac", "THR_MDL_FAC", 0, 0.0, 0.0, 1.0, "", "motor thrust model: thrust = (1-fac) u + fac u^2"),
]

AP_ROWS = [
    ("atc_input_tc", "ATC_INPUT_TC", 0, 0.15, 0.0, 1.0, "s", "attitude input shaping time constant"),
    ("atc_accel_r_max", "ATC_ACCEL_R_MAX", 0, 110000.0, 0.0, 180000.0, "cdeg/s/s", "roll acceleration limit"),
    ("atc_accel_p_max", "ATC_ACCEL_P_MAX", 0, 110000.0, 0.0, 180000.0, "cdeg/s/s", "pitch acceleration limit"),
    ("atc_accel_y_max", "ATC_ACCEL_Y_MAX", 0, 27000.0, 0.0, 72000.0, "cdeg/s/s", "yaw acceleration limit"),
    ("atc_ang_rll_p", "ATC_ANG_RLL_P", 0, 4.5, 0.0, 12.0, "1/s", "roll angle P (sqrt controller)"),
    ("atc_ang_pit_p", "ATC_ANG_PIT_P", 0, 4.5, 0.0, 12.0, "1/s", "pitch angle P"),
    ("atc_ang_yaw_p", "ATC_ANG_YAW_P", 0, 4.5, 0.0, 12.0, "1/s", "yaw angle P"),
    ("atc_rate_r_max", "ATC_RATE_R_MAX", 0, 0.0, 0.0, 1080.0, "deg/s", "roll rate limit (0 = none)"),
    ("atc_rate_p_max", "ATC_RATE_P_MAX", 0, 0.0, 0.0, 1080.0, "deg/s", "pitch rate limit (0 = none)"),
    ("atc_rate_y_max", "ATC_RATE_Y_MAX", 0, 0.0, 0.0, 1080.0, "deg/s", "yaw rate limit (0 = none)"),
    ("atc_rate_ff_enab", "ATC_RATE_FF_ENAB", 1, 1, 0, 1, "", "1: input shaping + rate feed-forward"),
    ("atc_angle_boost", "ATC_ANGLE_BOOST", 1, 1, 0, 1, "", "1: thrust / cos(lean)"),
    ("atc_thr_mix_max", "ATC_THR_MIX_MAX", 0, 0.5, 0.5, 0.9, "", "attitude over throttle priority in flight"),
    ("atc_thr_mix_min", "ATC_THR_MIX_MIN", 0, 0.1, 0.1, 0.25, "", "attitude over throttle priority landed"),
    ("mot_thst_expo", "MOT_THST_EXPO", 0, 0.65, -1.0, 1.0, "", "motor thrust curve exponent"),
    ("mot_spin_min", "MOT_SPIN_MIN", 0, 0.15, 0.0, 0.3, "", "lowest actuator output in flight"),
    ("mot_spin_max", "MOT_SPIN_MAX", 0, 0.95, 0.9, 1.0, "", "actuator output at full thrust"),
    ("mot_spin_arm", "MOT_SPIN_ARM", 0, 0.10, 0.0, 0.2, "", "actuator output when armed on the ground"),
    ("mot_yaw_headroom", "MOT_YAW_HEADROOM", 1, 200, 0, 500, "PWM", "yaw headroom kept under roll/pitch"),
    ("ins_gyro_filter", "INS_GYRO_FILTER", 0, 20.0, 0.0, 256.0, "Hz", "gyro low-pass (0 = off)"),
]
for _a, _rp in (("rll", True), ("pit", True), ("yaw", False)):
    AP_ROWS += [
        (f"atc_rat_{_a}_p", f"ATC_RAT_{_a.upper()}_P", 0, 0.135 if _rp else 0.18, 0.0, 2.5, "1/(rad/s)",
         f"{_a} rate P (normalized motor output)"),
        (f"atc_rat_{_a}_i", f"ATC_RAT_{_a.upper()}_I", 0, 0.135 if _rp else 0.018, 0.0, 2.0, "1/rad", f"{_a} rate I"),
        (f"atc_rat_{_a}_d", f"ATC_RAT_{_a.upper()}_D", 0, 0.0036 if _rp else 0.0, 0.0, 0.05, "s/rad",
         f"{_a} rate D (on the filtered error)"),
        (f"atc_rat_{_a}_ff", f"ATC_RAT_{_a.upper()}_FF", 0, 0.0, 0.0, 0.5, "1/(rad/s)", f"{_a} rate feed-forward"),
        (f"atc_rat_{_a}_imax", f"ATC_RAT_{_a.upper()}_IMAX", 0, 0.5, 0.0, 1.0, "", f"{_a} rate integrator limit"),
        (f"atc_rat_{_a}_fltt", f"ATC_RAT_{_a.upper()}_FLTT", 0, 20.0, 0.0, 100.0, "Hz", f"{_a} target low-pass"),
        (f"atc_rat_{_a}_flte", f"ATC_RAT_{_a.upper()}_FLTE", 0, 0.0 if _rp else 2.5, 0.0, 100.0, "Hz",
         f"{_a} error low-pass (0 = off)"),
        (f"atc_rat_{_a}_fltd", f"ATC_RAT_{_a.upper()}_FLTD", 0, 20.0 if _rp else 0.0, 0.0, 100.0, "Hz",
         f"{_a} derivative low-pass (0 = off)"),
    ]

PLANT_ROWS = [   # the ESC + motor behind either autopilot (both personalities show them)
    ("sim_mot_fac", "SIM_MOT_FAC", 0, 0.5, 0.0, 1.0, "", "plant motor curve: thrust/f_max = (1-k) c + k c^2"),
    ("sim_mot_tc", "SIM_MOT_TC", 0, 0.02, 0.0, 0.5, "s",
     "plant motor lag while an inner loop flies, unless SIM_MOT_TAU > 0 (then that one): one lag, never both"),
]

# An integrator's per-airframe values (PX4 airframe file / ArduPilot .parm), on top of the shipped defaults.
# OS4 (docs/sim_vehicle.md, "Inner loops", has the step responses that motivate each value):
# - THR_MDL_FAC: PX4 ships 0 (linear); the airframe file sets its motors' measured curve (SIM_MOT_FAC 0.5).
# - MC_YAWRATE_P 0.2 -> 0.4: the OS4's yaw authority is small (4 d w_max^2 / Izz = 23.6 rad/s^2 per unit), so
#   the shipped gain leaves a yaw-rate bandwidth (4.7 1/s) below MC_YAW_P (2.8): 19 % overshoot on a 30 deg
#   yaw step; 0.4 gives 0.3 %.
# - ATC_RAT_RLL/PIT_P = _I 0.135 -> 0.25, _D 0.0036 -> 0.006 (what an AUTOTUNE does: P = I): the shipped set
#   gives 11 % overshoot on a 10 deg roll step, this 2.4 %.
# - ATC_RAT_YAW_P 0.18 -> 1.5, _I 0.018 -> 0.15, _FLTE 2.5 -> 10 Hz: ArduPilot's yaw unit (2 d w_max^2 / Izz =
#   11.8 rad/s^2) is half PX4's; the shipped gains give 56 % overshoot on a 30 deg yaw step, these 2.5 %.
AIRFRAME_VALUES = {
    "OS4": {
        "thr_mdl_fac": 0.5,
        "mc_yawrate_p": 0.4,
        "atc_rat_rll_p": 0.25, "atc_rat_rll_i": 0.25, "atc_rat_rll_d": 0.006,
        "atc_rat_pit_p": 0.25, "atc_rat_pit_i": 0.25, "atc_rat_pit_d": 0.006,
        "atc_rat_yaw_p": 1.5, "atc_rat_yaw_i": 0.15, "atc_rat_yaw_flte": 10.0,
    },
}
