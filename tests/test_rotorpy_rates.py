"""The rates output to the RotorPy vehicle with RotorPy's own shipped rate gain k_w = 1 (quadlink/offboard/ratecmd.py).

RotorPy's cmd_ctbr is M = I k_w (w_cmd - w): physics checks that the rate quadlink sends, w + a / k_w, makes
RotorPy's own Multirotor (its allocator, rotors at the commanded speeds) produce the angular acceleration a; that
the tilt after holding a command for a freeze is the closed form of that first-order loop, and that the held-tilt
bound caps how hard a recovery may turn a tilt back (a pinned finding); and one lockstep flight
over UDP (vehicle time) within the issue's RotorPy criterion, 2 x the offline settling and <= 5 % overshoot, which
the rate-loop model of before (quadlink's attitude P on a 1 s rate loop) missed by 2.7-3 x.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rotorpy", reason="RotorPy not installed: pip install 'quadlink[rotorpy]' (in the test extra)")

from quadlink.core.model import coefficients  # noqa: E402
from quadlink.core.params import load_airframe  # noqa: E402
from quadlink.offboard.ratecmd import RateLoopInversion  # noqa: E402
from testkit import flightmatrix as fm  # noqa: E402


@pytest.mark.parametrize("k_w", [1.0, 46.64])
def test_sent_rate_gives_the_asked_angular_acceleration_in_rotorpy(k_w):
    """In RotorPy's own Multirotor (hummingbird, aero off, rotors at their commanded speeds): w' = a - I^-1 (w x I w)
    for the command w + a / k_w, although quadlink's torques U are computed with another vehicle's inertia (the OS4):
    the inertia cancels, only k_w enters."""
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    qp = dict(quad_params, k_w=k_w)
    mr = Multirotor(qp, control_abstraction="cmd_ctbr", aero=False, enable_ground=False)
    c = coefficients(load_airframe())                  # quadlink's model: not the hummingbird
    inv = RateLoopInversion(k_w, (c.b1, c.b2, c.b3))
    w = np.array([0.7, -0.4, 0.9])                     # FLU body rates [rad/s]
    a = np.array([6.0, -9.0, 2.5])                     # asked angular acceleration [rad/s^2]
    u = a / np.array([c.b1, c.b2, c.b3])               # the SMC's torques for it, in quadlink's model
    st = [0.05, w[0], -0.1, w[1], 0.3, w[2]] + [0.0] * 6          # paper state: phi p theta q psi r ...
    cmd = inv.command(st, tuple(u))
    state = {"x": np.array([0.0, 0.0, 5.0]), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": w,
             "wind": np.zeros(3), "rotor_speeds": np.zeros(4)}
    control = {"cmd_thrust": 0.5 * 9.81 * 1.2, "cmd_w": np.array(cmd)}
    state["rotor_speeds"] = mr.get_cmd_motor_speeds(state, control)   # motors settled (tau_m = 5 ms)
    assert np.all(state["rotor_speeds"] > 0) and np.all(state["rotor_speeds"] < qp["rotor_speed_max"])
    wdot = mr.statedot(state, control, 0.001)["wdot"]
    inertia = mr.inertia
    gyro = np.linalg.solve(inertia, np.cross(w, inertia @ w))
    np.testing.assert_allclose(wdot, a - gyro, rtol=1e-9, atol=1e-9)
    assert inv.n_link_limited == 0 and inv.n_freeze_limited == 0


@pytest.mark.parametrize("k_w", [1.0, 46.64, 5000.0])
def test_tilt_after_a_held_command_is_the_rate_loops_closed_form(k_w):
    """phi(T) = phi0 + g w0 + (T - g) w_cmd, g = (1 - e^-kT)/k, against an exact integration of w' = k (w_cmd - w);
    a fast loop tends to the held-rate bound phi0 + T w_cmd; a command the freeze bound clips holds |phi(T)| at
    tilt_safe."""
    inv = RateLoopInversion(k_w, (1.0, 1.0, 1.0))
    T, safe = 0.6, math.radians(45.0)
    inv.set_freeze(T, safe)
    phi0, w0, wc = 0.2, 1.3, -2.0
    n = 200000
    h = T / n
    phi, w = phi0, w0
    e = math.exp(-k_w * h)
    for _ in range(n):                                 # exact per step for the linear rate loop
        phi += wc * h + (w - wc) * (1.0 - e) / k_w
        w = wc + (w - wc) * e
    assert inv.tilt_after_hold(phi0, w0, wc) == pytest.approx(phi, abs=1e-9)
    if k_w > 1000.0:
        assert inv.tilt_after_hold(phi0, w0, wc) == pytest.approx(phi0 + T * wc, abs=1e-3)
    phi0, w0 = 0.1, 0.5
    st = [phi0, w0, 0.0, 0.0, 0.0, 0.0] + [0.0] * 6
    p, _, _ = inv.command(st, (15.0 * k_w, 0.0, 0.0))   # asks for 15 rad/s^2 more roll: clipped
    assert inv.n_freeze_limited == 1 and inv.n_link_limited == 0
    assert inv.tilt_after_hold(phi0, w0, p) == pytest.approx(safe, abs=1e-9)


def test_held_rates_are_the_constant_rates_that_tilt_as_far():
    """held_rates (what the freeze guard's toward-target bound reasons about) and command_for_held are inverses, and
    angle + T x held rate is the closed-form tilt after the hold."""
    inv = RateLoopInversion(1.0, (1.0, 1.0, 1.0))
    inv.set_freeze(0.6, math.radians(45.0))
    st = [0.1, 0.8, -0.2, -0.5, 0.0, 0.0] + [0.0] * 6
    cmd = (2.0, -3.0)
    held = inv.held_rates(st, cmd)
    assert 0.1 + 0.6 * held[0] == pytest.approx(inv.tilt_after_hold(0.1, 0.8, 2.0))
    assert -0.2 + 0.6 * held[1] == pytest.approx(inv.tilt_after_hold(-0.2, -0.5, -3.0))
    assert inv.command_for_held(st, held) == pytest.approx(cmd)


def test_rates_output_flies_rotorpys_own_rate_loop_within_2x_offline(tmp_path):
    """`sim-vehicle --physics rotorpy` (hummingbird, k_w = 1 as RotorPy ships it), lockstep (vehicle time), the
    (2, 0, -2) step with a 90 deg turn, --output rates: measured 1.29 / - / 1.29 x offline, overshoot 1.4 % (before
    ratecmd.py: x not settled within the hold, z 3.57 x; with ratecmd.py but before the lift-off fix of
    physics_rotorpy.py 2.53 x)."""
    case = fm.Case("px4", "rates", "2,0,-2@90", vehicle_args=("--physics", "rotorpy"), fly_args=("--no-plots",))
    o = fm.judge(fm.run_case(case, tmp_path / "flight"), max_settling_ratio=2.0)
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    link = o.metrics["link"]
    assert link["control_clock"] == "frames" and link["inner_response"]["kind"] == "rotorpy"
    assert link["rate_inversion_k_w_1_s"] == 1.0


def test_the_held_tilt_bound_caps_a_recoverys_counter_torque_at_half_the_links():
    """A pinned finding (docs/flying-real-vehicles.md, session 20 ROT20): through the inversion a recovery's command is
    a torque too, so the held-tilt bound (|phi(T)| <= 45 deg after a 0.6 s hold) limits how hard the tilt a freeze left
    may be turned back. At the resume of the listed (3, -2, -4) frozen 0.6 s at 0.8 of the step (pitch 18.5 deg toward
    the target, q 0.57 rad/s) it lets through -9.75 rad/s^2 of the link's -(19.5 - 0.57) = -18.9: the attitude SMC's
    command sat on it, the tilt took 0.5 s to turn back and x passed the target by 1.3 m."""
    inv = RateLoopInversion(1.0, (1.0, 1.0, 1.0))
    inv.set_freeze(0.6, math.radians(45.0))
    th, q = math.radians(18.5), 0.57
    st = [0.0, 0.0, th, q, 0.0, 0.0] + [0.0] * 6
    _, qc, _ = inv.command(st, (0.0, -50.0, 0.0))      # asks -50 rad/s^2 of pitch back
    assert inv.n_freeze_limited == 1 and inv.n_link_limited == 0
    a_back = inv.k_w * (qc - q)
    assert a_back == pytest.approx(-9.7458, abs=1e-3)
    assert inv.tilt_after_hold(th, q, qc) == pytest.approx(-math.radians(45.0), abs=1e-9)
    assert -a_back < 0.55 * inv.k_w * (inv.rate_max - q)
