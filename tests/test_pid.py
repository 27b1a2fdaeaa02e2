"""The PX4-style cascaded PID (quadlink.control.pid): equilibria, closed-form linear responses, the integral
action against a closed-form steady-state error, limits, batch == scalar, and the 10 m step settling."""
import dataclasses
import math

import numpy as np
import pytest

from quadlink.control.pid import PIDController, PIDGains
from quadlink.control.protocol import Reference
from quadlink.core.model import hover_state
from quadlink.core.params import load_airframe
from quadlink.core.state import VehicleState
from quadlink.analysis.metrics import sim_metrics
from quadlink.sim.batch import Stacked, simulate_batch
from quadlink.sim.closedloop import simulate

AF = load_airframe()
PD_ONLY = PIDGains(vel_i_xy_1_s2=0.0, vel_d_xy_ratio=0.0, vel_i_z_1_s2=0.0)   # the linear P / PD cascade


def test_defaults_are_px4s():
    """The PX4 parameter defaults the controller carries (mc_pos_control, mc_att_control, mc_rate_control)."""
    g = PIDGains()
    assert (g.pos_p_xy_1_s, g.pos_p_z_1_s, g.vel_p_xy_1_s, g.vel_i_xy_1_s2, g.vel_d_xy_ratio) == (0.95, 1.0, 1.8, 0.4, 0.2)
    assert (g.vel_p_z_1_s, g.vel_i_z_1_s2, g.vel_d_z_ratio, g.tilt_max_deg) == (4.0, 2.0, 0.0, 45.0)
    assert (g.att_p_roll_1_s, g.att_p_pitch_1_s, g.att_p_yaw_1_s, g.yaw_weight) == (6.5, 6.5, 2.8, 0.4)
    assert (g.rate_p_roll_s, g.rate_i_roll, g.rate_d_roll_s2, g.rate_int_lim_roll) == (0.15, 0.2, 0.003, 0.3)
    assert (g.rate_p_yaw_s, g.rate_i_yaw, g.rate_d_yaw_s2) == (0.2, 0.1, 0.0)
    with pytest.raises(ValueError, match="tilt_max_deg"):
        PIDGains(tilt_max_deg=95.0)
    with pytest.raises(ValueError, match="vel_p_xy_1_s"):
        PIDGains(vel_p_xy_1_s=-1.0)


def test_z_step_is_the_critically_damped_second_order_response():
    """z: thrust acts directly, so z'' = K_v (K_p (r - z) - z'): with K_p = 1, K_v = 4 (PX4), omega_n = 2 rad/s,
    zeta = 1: z(t) = r (1 - (1 + 2 t) e^(-2 t))."""
    res = simulate(AF, PD_ONLY, (0.0, 0.0, 0.1), 6.0, controller="pid")
    t, z = res.col("t"), res.col("z")
    wn = math.sqrt(PD_ONLY.vel_p_z_1_s * PD_ONLY.pos_p_z_1_s)
    assert PD_ONLY.vel_p_z_1_s / (2.0 * wn) == 1.0
    pred = 0.1 * (1.0 - (1.0 + wn * t) * np.exp(-wn * t))
    assert np.max(np.abs(z - pred)) < 0.004 * 0.1


def _linear_cascade_x(g: PIDGains, t, step):
    """x-axis step response of the linearized cascade (small angles, a_x = g theta): position P -> velocity P ->
    theta_d = a/g -> attitude P -> rate PID (D on the 30 Hz low-passed derivative) -> I_yy q' = torque; the exact
    solution of the 6-state linear ODE x' = A x + B r (eigendecomposition)."""
    G = AF.gravity_m_s2
    kp, kv, P = g.pos_p_xy_1_s, g.vel_p_xy_1_s, g.att_p_pitch_1_s
    tau = AF.torque_max_roll_N_m / AF.iyy_kg_m2             # normalized torque 1 -> angular acceleration
    Kp, Ki, Kd = g.rate_p_pitch_s * tau, g.rate_i_pitch * tau, g.rate_d_pitch_s2 * tau
    wc = 2.0 * math.pi * g.gyro_deriv_cutoff_hz
    qd = np.array([-P * kv * kp / G, -P * kv / G, -P, 0.0, 0.0, 0.0])   # q_d = qd . state + P kv kp / G r
    qd_r = P * kv * kp / G
    A, B = np.zeros((6, 6)), np.zeros(6)               # state (x, v, theta, q, rate integral, filtered q')
    A[0, 1], A[1, 2], A[2, 3] = 1.0, G, 1.0
    A[3] = Kp * qd + np.array([0.0, 0.0, 0.0, -Kp, 1.0, -Kd])
    B[3] = Kp * qd_r
    A[4] = Ki * qd + np.array([0.0, 0.0, 0.0, -Ki, 0.0, 0.0])
    B[4] = Ki * qd_r
    A[5] = wc * A[3]
    A[5, 5] -= wc
    B[5] = wc * B[3]
    w, V = np.linalg.eig(A)
    Vi = np.linalg.inv(V)
    return np.array([np.linalg.solve(A, (V @ np.diag(np.exp(w * tt)) @ Vi - np.eye(6)) @ B)[0].real
                     for tt in t]) * step


def test_x_step_matches_the_linearized_cascade():
    res = simulate(AF, PD_ONLY, (0.1, 0.0, 0.0), 8.0, controller="pid")
    t, x = res.col("t"), res.col("x")
    pred = _linear_cascade_x(PD_ONLY, t, 0.1)
    assert np.max(np.abs(x - pred)) < 0.005 * 0.1
    # and the outer loop alone is the second-order K_v (K_p e - v): omega_n^2 = K_v K_p, 2 zeta omega_n = K_v,
    # which the inner loops delay by a few % of the step only
    wn, zeta = math.sqrt(1.8 * 0.95), 1.8 / (2.0 * math.sqrt(1.8 * 0.95))
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    second = 0.1 * (1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta * zeta)
                                                   * np.sin(wd * t)))
    assert np.max(np.abs(x - second)) < 0.08 * 0.1


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_velocity_integrator_removes_the_steady_state_error_of_a_heavier_vehicle():
    """Believed mass m, true mass 1.2 m: hover needs a_z = g (M/m - 1); with I off the P cascade settles where
    K_v K_p e_z = g (M/m - 1), i.e. e_z = 0.4905 m; PX4's velocity integrator (MPC_Z_VEL_I_ACC) removes it."""
    plant = dataclasses.replace(AF, mass_kg=1.2 * AF.mass_kg)
    # 6 s: the P cascade on the heavier plant is z'' = (K_v/1.2)(K_p e - z'), decaying at zeta omega_n = 1.67 /s
    # (its transient is ~5e-5 m by then, 1e-4 of e_z: the 1e-3 check below holds); the integrator's slowest pole
    # is ~0.45 /s, hence 20 s for that run
    no_i = simulate_batch(plant, PD_ONLY, (0.0, 0.0, 1.0), 6.0, model=AF, controller="pid")
    e_pred = AF.gravity_m_s2 * 0.2 / (PD_ONLY.vel_p_z_1_s * PD_ONLY.pos_p_z_1_s)
    assert no_i.final_error_m[0, 2] == pytest.approx(e_pred, rel=1e-3)
    with_i = simulate_batch(plant, PIDGains(), (0.0, 0.0, 1.0), 20.0, model=AF, controller="pid")
    assert abs(with_i.final_error_m[0, 2]) < 1e-3


def test_ten_metre_step_settles_within_the_limits():
    res = simulate(AF, None, (10.0, 10.0, 10.0), 20.0, controller="pid")
    m = sim_metrics(res)
    assert not res.diverged
    for ax in "xyz":
        assert m[ax]["settling_time_s"] is not None and m[ax]["settling_time_s"] < 10.0
    assert abs(m["x"]["settling_time_s"] - m["y"]["settling_time_s"]) < 0.1        # symmetric in x and y
    # vertical speed limits (MPC_Z_VEL_MAX_UP 3 m/s) and the tilt limit (45 deg; the attitude loop overshoots it
    # by its tracking error only)
    assert res.internals["vz_sp_m_s"].max() <= 3.0 and res.col("vz").max() < 3.0 * 1.1
    assert np.hypot(res.internals["vx_sp_m_s"], res.internals["vy_sp_m_s"]).max() <= 12.0 + 1e-9
    tilt = np.degrees(np.arccos(np.cos(res.col("phi")) * np.cos(res.col("theta"))))
    assert tilt.max() < 45.0 + 5.0
    ax_sp = res.internals["ax_sp_m_s2"]
    assert np.all(np.isfinite(ax_sp))


def test_attitude_stage_outputs_the_thrust_direction():
    """Output "attitude": the attitude whose body z is the (tilt-limited) thrust direction (bodyzToAttitude)."""
    ctl = PIDController(AF, PIDGains(), 250.0, output="attitude")
    st = VehicleState.from_model(hover_state(5.0))
    ref = Reference((0.0, 0.0, 5.0), yaw_rad=0.7)
    ctl.reset(st, ref)
    cmd = ctl.update(st, ref, 0.0)
    assert cmd.attitude_rad == pytest.approx((0.0, 0.0, 0.7), abs=1e-12)
    far = Reference((100.0, 0.0, 5.0), yaw_rad=0.0)          # saturated: the tilt limit in pitch (nose down = +x)
    ctl.reset(st, far)
    cmd = ctl.update(st, far, 0.0)
    assert cmd.attitude_rad[1] == pytest.approx(math.radians(45.0), abs=1e-9) and abs(cmd.attitude_rad[0]) < 1e-12


def test_yaw_weight_gives_roll_and_pitch_priority():
    """mc_att_control: with yaw weight w the yaw part of the error is scaled by w (then divided out of the gain),
    so a pure yaw error is corrected at MC_YAW_P, and a tilt error is not slowed by a simultaneous yaw error."""
    ctl = PIDController(AF, PIDGains(), 250.0, output="rates")
    st = VehicleState.from_model(hover_state(5.0))
    ref = Reference((0.0, 0.0, 5.0), yaw_rad=0.2)
    ctl.reset(st, ref)
    r = ctl.update(st, ref, 0.0).rates_rad_s
    assert r[2] == pytest.approx(2.0 * math.sin(0.4 * 0.2 / 2.0) * 2.8 / 0.4, rel=1e-9)
    assert abs(r[0]) < 1e-12 and abs(r[1]) < 1e-12


@pytest.mark.slow          # 1.7-2.2 s of CPU in `make check` at load ~4 (three 6 s flights and one batch of them)
def test_batch_equals_scalar():
    masses = [0.55, 0.65, 0.8]
    plant = Stacked.broadcast(AF, 3, mass_kg=masses)
    rb = simulate_batch(plant, None, (10.0, -5.0, 8.0), 6.0, yaw_rad=0.3, record=True, controller="pid")
    for i in range(3):
        rs = simulate(plant.row(i), None, (10.0, -5.0, 8.0), 6.0, yaw_rad=0.3, controller="pid")
        np.testing.assert_allclose(rb.log[:, :21, i], rs.log[:, :21], rtol=0, atol=1e-9)
        ok = ~np.isnan(rs.log[:, 21:])
        np.testing.assert_allclose(rb.log[:, 21:, i][ok], rs.log[:, 21:][ok], rtol=0, atol=1e-9)
