"""Rigid-body kinematics of the plant (quadlink.core.kinematics, model kinematics="rigid"), tested by physics:
a yaw at p = q = 0 keeps a rigid body's thrust direction fixed in the world (closed form: R(t) = R0 Rz(r t)),
the map is the one R' = R [w]x gives, a torque-free body keeps its world angular momentum, and the paper's
kinematics (phi' = p, ...) does none of these; sim_vehicle's autopilot inner loops fly the rigid plant."""
import math
import random
import subprocess
import sys

import numpy as np
import pytest

from quadlink.control.protocol import BodyWrench
from quadlink.core import kinematics, model
from quadlink.core.model import PHI, PSI, P, Q, R, THETA, coefficients, hover_state, mechanical_energy_J, rk4_steps
from quadlink.core.params import load_airframe
from sim_vehicle.physics import Physics
from tests.inner_helpers import fly, hover_cmd, hovering

AF = load_airframe()
C = coefficients(AF)
WH = AF.omega_hover_rad_s
INERTIA = np.diag([AF.ixx_kg_m2, AF.iyy_kg_m2, AF.izz_kg_m2])


def rot(phi, th, psi):
    """Body (FLU) -> world (z up), ZYX: Rz(psi) Ry(theta) Rx(phi), as quadlink.core.model's thrust rows."""
    c, s = math.cos, math.sin
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    ry = np.array([[c(th), 0, s(th)], [0, 1, 0], [-s(th), 0, c(th)]])
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    return rz @ ry @ rx


def rot_of(x):
    return rot(x[PHI], x[THETA], x[PSI])


def yawing_at_tilt(kin, seconds=1.5, r=2.0, phi=0.12, th=-0.08):
    """Hover thrust on all rotors (no torque: p, q, r stay constant), p = q = 0, yawing at r [rad/s] at a tilt."""
    x = hover_state(10.0)
    x[PHI], x[THETA], x[R] = phi, th, r
    return x, rk4_steps(0.0, x, [WH] * 4, C, 1e-3, int(round(seconds / 1e-3)), kinematics=kin)


def test_yaw_at_tilt_keeps_the_thrust_direction_world_fixed_on_a_rigid_body():
    x0, x1 = yawing_at_tilt("rigid")
    r0, r1 = rot_of(x0), rot_of(x1)
    assert np.allclose(r1 @ [0, 0, 1], r0 @ [0, 0, 1], atol=1e-9)                 # body z (thrust) world-fixed
    c, s = math.cos(2.0 * 1.5), math.sin(2.0 * 1.5)
    assert np.allclose(r1, r0 @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), atol=1e-9)   # closed form R0 Rz(r t)
    assert (x1[P], x1[Q], x1[R]) == pytest.approx((0.0, 0.0, 2.0), abs=1e-12)


def test_yaw_at_tilt_turns_the_thrust_with_the_heading_on_the_paper_kinematics():
    x0, x1 = yawing_at_tilt("paper")
    assert (x1[PHI], x1[THETA]) == pytest.approx((x0[PHI], x0[THETA]), abs=1e-12)   # the Euler tilt is carried
    n0, n1 = rot_of(x0) @ [0, 0, 1], rot_of(x1) @ [0, 0, 1]
    turned = math.atan2(n1[1], n1[0]) - math.atan2(n0[1], n0[0])
    assert math.remainder(turned, 2 * math.pi) == pytest.approx(math.remainder(3.0, 2 * math.pi), abs=1e-9)


def _random_attitude_and_rates(rng):
    return (rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3),
            rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-5, 5))


def test_euler_rates_are_those_of_R_dot_equals_R_omega_cross():
    rng = random.Random(7)
    eps = 1e-6
    for _ in range(50):
        phi, th, psi, p, q, r = _random_attitude_and_rates(rng)
        d = kinematics.euler_rates(phi, th, p, q, r)
        r_dot = (rot(phi + eps * d[0], th + eps * d[1], psi + eps * d[2])
                 - rot(phi - eps * d[0], th - eps * d[1], psi - eps * d[2])) / (2 * eps)
        w_cross = np.array([[0, -r, q], [r, 0, -p], [-q, p, 0]])
        assert np.allclose(r_dot, rot(phi, th, psi) @ w_cross, atol=1e-6)


def test_body_rates_and_euler_rates_round_trip():
    rng = random.Random(11)
    for _ in range(200):
        phi, th, _psi, p, q, r = _random_attitude_and_rates(rng)
        e = kinematics.euler_rates(phi, th, p, q, r)
        assert kinematics.body_rates(phi, th, *e) == pytest.approx((p, q, r), abs=1e-9)
        assert kinematics.euler_rates(phi, th, *kinematics.body_rates(phi, th, p, q, r)) == pytest.approx(
            (p, q, r), abs=1e-9)
    # numpy arrays: the same numbers element by element
    a = np.array([0.3, -0.2]), np.array([0.1, 0.5])
    e = kinematics.euler_rates(*a, np.array([1.0, -2.0]), np.array([0.5, 0.0]), np.array([-1.0, 3.0]), trig=np)
    assert np.allclose(kinematics.body_rates(*a, *e, trig=np), [[1.0, -2.0], [0.5, 0.0], [-1.0, 3.0]])


def tumbling(kin, seconds=2.0):
    """Rotors stopped (no thrust, no torque, no gyroscopic input), tumbling about all three axes, falling."""
    x = hover_state(100.0)
    x[PHI], x[THETA], x[PSI], x[P], x[Q], x[R] = 0.2, -0.3, 0.5, 1.5, -2.0, 3.0
    out = [x]
    for _ in range(int(round(seconds / 0.01))):
        out.append(rk4_steps(0.0, out[-1], [0.0] * 4, C, 1e-3, 10, kinematics=kin))
    return out


def world_momentum(x):
    return rot_of(x) @ INERTIA @ [x[P], x[Q], x[R]]


def test_torque_free_rigid_body_keeps_its_world_angular_momentum_and_energy():
    traj = tumbling("rigid")
    h0, e0 = world_momentum(traj[0]), mechanical_energy_J(traj[0], C, AF)
    assert np.linalg.norm(h0) > 1e-3
    for x in traj:
        assert np.allclose(world_momentum(x), h0, atol=1e-9 + 1e-7 * np.linalg.norm(h0))
        assert mechanical_energy_J(x, C, AF) == pytest.approx(e0, rel=1e-9, abs=1e-9)


def test_the_paper_kinematics_does_not_keep_the_world_angular_momentum():
    traj = tumbling("paper")
    h0 = world_momentum(traj[0])
    assert np.linalg.norm(world_momentum(traj[-1]) - h0) > 0.1 * np.linalg.norm(h0)


@pytest.mark.parametrize("mutant", [
    lambda phi, th, p, q, r, trig=math: (p - (q * math.sin(phi) + r * math.cos(phi)) * math.tan(th),
                                          q * math.cos(phi) - r * math.sin(phi),
                                          (q * math.sin(phi) + r * math.cos(phi)) / math.cos(th)),
    lambda phi, th, p, q, r, trig=math: (p + (q * math.sin(phi) + r * math.cos(phi)) * math.tan(th),
                                          q * math.cos(phi) + r * math.sin(phi),
                                          (q * math.sin(phi) + r * math.cos(phi)) / math.cos(th)),
    lambda phi, th, p, q, r, trig=math: (p + (q * math.sin(phi) + r * math.cos(phi)) * math.tan(th),
                                          q * math.cos(phi) - r * math.sin(phi),
                                          (q * math.sin(phi) - r * math.cos(phi)) / math.cos(th)),
])
def test_a_sign_mutation_of_the_kinematics_breaks_the_physics(monkeypatch, mutant):
    monkeypatch.setattr(kinematics, "euler_rates", mutant)
    x0, x1 = yawing_at_tilt("rigid")
    moved = np.linalg.norm(rot_of(x1) @ [0, 0, 1] - rot_of(x0) @ [0, 0, 1])
    h0, h1 = world_momentum(tumbling("rigid")[0]), world_momentum(tumbling("rigid")[-1])
    assert moved > 1e-3 or np.linalg.norm(h1 - h0) > 1e-3 * np.linalg.norm(h0)


def test_bad_kinematics_name_is_refused():
    with pytest.raises(ValueError, match="paper, rigid"):
        model.rk4_steps(0.0, hover_state(), [WH] * 4, C, 1e-3, 1, kinematics="euler")
    with pytest.raises(ValueError, match="paper, rigid"):
        Physics(AF).set_kinematics("Rigid")


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_sim_vehicle_plant_is_rigid_while_the_inner_loop_flies_and_the_papers_for_a_wrench(autopilot):
    """Yawing at a tilt: under attitude setpoints (the autopilot's inner loop) the world tilt stays put; under a
    BodyWrench (the actuator output, the paper's twin) the Euler tilt is carried with the heading."""
    assert Physics(AF).kinematics == "paper"                      # the paper SMC onboard (--inner-loop paper)
    for wrench in (False, True):
        ph, loop = hovering(autopilot)
        ph.x[PHI], ph.x[THETA], ph.x[R] = 0.05, 0.0, 1.0
        cmd = (BodyWrench(loop.hover * loop.thrust_max_N, (0.0, 0.0, 0.0)) if wrench
               else hover_cmd(loop, (0.05, 0.0, 0.0)))
        ph.set_rotor_command(cmd)
        for _ in range(5):
            ph.step()
        if wrench:                         # phi' = p = 0: the roll stays 0.05
            assert ph.x[PHI] == pytest.approx(0.05, abs=1e-4) and abs(ph.x[THETA]) < 1e-4
        else:                              # theta' = -r sin phi: the tilt turns into pitch at once
            assert ph.x[THETA] < -1e-4


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("kin, max_err_deg", [("rigid", 2.0), ("paper", None)])
def test_autopilot_holds_a_world_fixed_tilt_through_a_turn_on_the_rigid_plant(autopilot, kin, max_err_deg):
    """4 deg tilt toward 135 deg (world), the heading commanded round at 2 rad/s: the realized thrust direction
    stays within 2 deg on the rigid plant; on the paper plant it lags the turn by >= 8 deg (FLYY, docs 11.10)."""
    ph, loop = hovering(autopilot)
    ph.attach_inner(loop, kin)
    tilt, az = math.radians(4.0), math.radians(135.0)
    n_w = np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])

    def command(t):
        psi = 2.0 * max(0.0, t - 0.5)
        n_h = rot(0.0, 0.0, -psi) @ n_w                       # the thrust direction in the heading's frame
        return hover_cmd(loop, (-math.asin(n_h[1]), math.atan2(n_h[0], n_h[2]), psi))

    trace = fly(ph, command, 2.0)
    errs = []
    for t, x in trace:
        if t > 1.0:
            n = rot_of(x) @ [0, 0, 1]
            errs.append(abs(math.degrees(math.remainder(math.atan2(n[1], n[0]) - az, 2 * math.pi))))
    assert abs(trace[-1][1][R]) > 1.0                             # it is turning
    if max_err_deg is None:
        assert max(errs) > 8.0
    else:
        assert max(errs) < max_err_deg


def test_cli_kinematics_flag_is_validated():
    run = [sys.executable, "-m", "sim_vehicle", "--kinematics", "euler"]
    res = subprocess.run(run, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "--kinematics" in res.stderr
    res = subprocess.run([sys.executable, "-m", "sim_vehicle", "--physics", "rotorpy", "--kinematics", "rigid"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "--kinematics" in res.stderr and "Traceback" not in res.stderr
