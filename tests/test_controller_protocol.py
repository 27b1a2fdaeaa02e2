"""The controller seam: every controller x output stage conforms to quadlink.control.protocol; the factory
validates its arguments; frames convert the state and command types; one divergence definition; the
vehicle's onboard position modes run the same control step as the offline loop."""
import math
import re

import numpy as np
import pytest

from quadlink.control import make_controller
from quadlink.control.protocol import (COMMAND_OF_OUTPUT, OUTPUT_STAGES, BodyWrench, Controller, Reference,
                                       ThrustAttitude, ThrustRates)
from quadlink.control.registry import CONTROLLERS
from quadlink.core import frames
from quadlink.core.model import coefficients, hover_state
from quadlink.core.ops import ARRAY
from quadlink.core.params import load_airframe, load_gains
from quadlink.core.state import StateBatch, VehicleState
from quadlink.sim import loop
from quadlink.sim.monitor import FLIGHT, OFFLINE, Monitor

AF = load_airframe()
G = load_gains()
UNIT = re.compile(r"_(m|rad|N|N_m|m_s|rad_s|m_s2)$")


def _gains(name):
    return None if name == "pid" else G


@pytest.mark.parametrize("output", OUTPUT_STAGES)
@pytest.mark.parametrize("name", CONTROLLERS)
def test_every_controller_and_stage_conforms(name, output):
    ctl = make_controller(name, AF, _gains(name), 250.0, output=output)
    assert isinstance(ctl, Controller) and ctl.output == output and ctl.rate_hz == 250.0 and ctl.name == name
    x = hover_state(2.0)
    x[0], x[3] = 0.05, -0.2                                  # a little roll and pitch rate: non-trivial internals
    st = VehicleState.from_model(x, 0.0, 3.0)
    ref = Reference((1.0, -2.0, 3.0), yaw_rad=0.3)
    ctl.reset(st, ref)
    for i in range(5):
        cmd = ctl.update(st, ref, i / 250.0)
        assert type(cmd) is COMMAND_OF_OUTPUT[output] and cmd.frame == "paper"
    values = (cmd.thrust_N,) + tuple(getattr(cmd, f) for f in ("torque_N_m", "attitude_rad", "rates_rad_s")
                                     if hasattr(cmd, f))[0]
    assert all(isinstance(v, float) and math.isfinite(v) for v in values)
    assert 0.0 <= cmd.thrust_N <= AF.thrust_max_N           # (the as-printed altitude law asks for 0: it falls)
    d = ctl.internals()
    assert tuple(d) == tuple(ctl.internals_names) and tuple(d.values()) == tuple(ctl.internals_values())
    assert all(UNIT.search(k) for k in d), [k for k in d if not UNIT.search(k)]
    assert all(math.isfinite(v) for v in d.values())
    for k in ("x_ref_m", "y_ref_m", "z_ref_m", "phi_ref_rad", "theta_ref_rad", "psi_ref_rad", "U1_N"):
        assert k in d                                        # what the recorders fill their common columns from


@pytest.mark.parametrize("name", CONTROLLERS)
def test_batch_version_returns_arrays_equal_to_the_float_one(name):
    n = 3
    ctl_s = make_controller(name, AF, _gains(name), 250.0)
    ctl_a = make_controller(name, AF, _gains(name), 250.0, ops=ARRAY)
    x = hover_state(1.0)
    x[2], x[11] = 0.1, 0.5
    xs, xa = VehicleState.from_model(x), StateBatch.from_model([np.full(n, v) for v in x])
    ref_s, ref_a = Reference((2.0, 1.0, 3.0)), Reference(tuple(np.full(n, v) for v in (2.0, 1.0, 3.0)))
    ctl_s.reset(xs, ref_s)
    ctl_a.reset(xa, ref_a)
    for i in range(20):
        cs, ca = ctl_s.update(xs, ref_s, i / 250.0), ctl_a.update(xa, ref_a, i / 250.0)
    assert np.shape(ca.thrust_N) == (n,)
    np.testing.assert_allclose(ca.thrust_N, cs.thrust_N, rtol=1e-12)
    np.testing.assert_allclose(np.array(ca.torque_N_m), np.array(cs.torque_N_m)[:, None] * np.ones(n), atol=1e-12)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_hover_at_the_target_is_an_equilibrium(name):
    """At rest at the target, level: the weight and no torque, level attitude, zero rates, for every stage."""
    for output in OUTPUT_STAGES:
        ctl = make_controller(name, AF, _gains(name), 250.0, output=output)
        st = VehicleState.from_model(hover_state(5.0, 1.0, 2.0))
        ref = Reference((1.0, 2.0, 5.0))
        ctl.reset(st, ref)
        for i in range(3):
            cmd = ctl.update(st, ref, i / 250.0)
        assert cmd.thrust_N == pytest.approx(AF.weight_N, rel=1e-12)
        vec = cmd.torque_N_m if output == "wrench" else cmd.attitude_rad if output == "attitude" else cmd.rates_rad_s
        assert max(abs(v) for v in vec) < 1e-12


def test_factory_errors_name_the_bad_value():
    with pytest.raises(ValueError, match="'lqr'"):
        make_controller("lqr", AF, G)
    with pytest.raises(ValueError, match="'thrust'"):
        make_controller("smc", AF, G, output="thrust")
    with pytest.raises(ValueError, match="'bogus'"):
        make_controller("smc", AF, G, bogus=1)
    with pytest.raises(ValueError, match="as_printed"):
        make_controller("smc-as-printed", AF, G, as_printed="yes")
    with pytest.raises(ValueError, match="PIDGains"):
        make_controller("pid", AF, G)                        # the SMC's gains are not the PID's
    with pytest.raises(TypeError, match="VehicleState"):
        make_controller("smc", AF, G).reset(hover_state(), Reference((0.0, 0.0, 1.0)))


def test_the_offline_plant_refuses_a_partial_command():
    with pytest.raises(ValueError, match="ThrustAttitude"):
        loop.allocate(ThrustAttitude(6.0, (0.0, 0.0, 0.0)), coefficients(AF))


# --- frames ---------------------------------------------------------------------------------------------------
def test_frames_convert_the_state_types_both_ways():
    s = VehicleState((1.0, 2.0, 3.0), (0.4, -0.5, 0.6), (0.1, 0.2, 3.0), (0.3, 0.4, -0.5), 7.0, "paper", 12.0)
    m = frames.to_mavlink(s)
    assert m.frame == "mavlink" and m.position_m == (1.0, -2.0, -3.0) and m.velocity_m_s == (0.4, 0.5, -0.6)
    assert m.attitude_rad == pytest.approx((0.1, -0.2, -3.0)) and m.rates_rad_s == (0.3, -0.4, 0.5)
    assert m.t_s == 7.0 and m.omega_rel_rad_s == 12.0
    back = frames.to_paper(m)
    assert back.frame == "paper" and back.position_m == s.position_m and back.rates_rad_s == s.rates_rad_s
    assert back.attitude_rad == pytest.approx(s.attitude_rad)
    with pytest.raises(ValueError, match="paper-frame"):
        frames.to_mavlink(m)
    rng = np.random.default_rng(1)
    b = StateBatch(*(rng.normal(size=(5, 3)) for _ in range(4)))
    bm = frames.to_mavlink(b)
    for i in range(5):                                       # the batch conversion is the per-vehicle one
        one = frames.to_mavlink(b.vehicle(i))
        np.testing.assert_allclose(bm.vehicle(i).attitude_rad, one.attitude_rad, atol=1e-15)
        np.testing.assert_allclose(bm.vehicle(i).position_m, one.position_m, atol=0)
    np.testing.assert_allclose(frames.to_paper(bm).rates_rad_s, b.rates_rad_s, atol=0)


def test_frames_convert_every_command_and_agree_with_the_encoders_helpers():
    cmds = (BodyWrench(6.0, (0.01, -0.02, 0.003)), ThrustAttitude(6.5, (0.1, -0.2, 0.3), (0.0, 0.1, 0.2)),
            ThrustRates(7.0, (0.5, -0.6, 0.7)))
    for c in cmds:
        m = frames.to_mavlink(c)
        assert m.frame == "mavlink" and m.thrust_N == c.thrust_N and type(m) is type(c)
        back = frames.to_paper(m)
        assert back.frame == "paper"
        for f in ("torque_N_m", "attitude_rad", "rates_ff_rad_s", "rates_rad_s"):
            if hasattr(c, f):
                assert getattr(back, f) == pytest.approx(getattr(c, f), abs=1e-15)
    att = frames.to_mavlink(cmds[1]).attitude_rad
    q = frames.euler_to_quat(*att)                           # what SET_ATTITUDE_TARGET carries
    assert frames.quat_to_euler(frames.flip_quat(q)) == pytest.approx(cmds[1].attitude_rad, abs=1e-12)


def test_yaw_and_altitude_helpers():
    assert frames.yaw_ned_from_paper(0.5) == pytest.approx(-0.5)
    assert frames.yaw_paper_from_ned(frames.yaw_ned_from_paper(3.0)) == pytest.approx(3.0)
    assert frames.ned_from_paper((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0) == frames.paper_from_ned((1.0, 2.0, 3.0))
    assert frames.up_from_down(-4.0) == 4.0


# --- one divergence definition -----------------------------------------------------------------------------
def test_flight_guard_and_offline_loops_share_the_monitor():
    from quadlink.offboard.linkguard import LinkGuard
    guard = LinkGuard(None, 1)
    rng = np.random.default_rng(3)
    start, target = (0.0, 0.0, 0.0), (10.0, 10.0, 10.0)
    mon = Monitor(FLIGHT, start, target)
    for _ in range(200):
        x = list(rng.normal(0.0, 12.0, 12))
        x[0], x[2] = rng.normal(0.0, 0.8, 2)
        assert (guard.divergence(x, start, target) is None) == mon.ok(x)
    # the offline envelope is the paper's eq (1) bound and 3 x the distance + 10 m
    off = Monitor(OFFLINE, start, target)
    x = hover_state()
    x[8] = 10.0 - (3.0 * math.sqrt(300.0) + 10.0) - 0.01     # just outside, along x
    x[10], x[6] = 10.0, 10.0
    assert not off.ok(x) and "position error" in off.reason(x)
    x[8] = 10.0
    x[0] = 0.5 * math.pi + 1e-9
    assert not off.ok(x) and "tumbled" in off.reason(x)


# --- one closed-loop step: the vehicle's onboard position modes == the offline loop's control step ------------
@pytest.mark.process                   # the vehicle binds a (never used) UDP port on 127.0.0.1
@pytest.mark.parametrize("name", ["smc", "pid"])
def test_vehicle_onboard_step_is_the_offline_control_step(name):
    from sim_vehicle.vehicle import Config, Vehicle
    v = Vehicle(Config(outs=("udpin:127.0.0.1:0",), quiet=True, position_controller=name))
    try:
        fc, ph = v.fc, v.physics
        ph.x = hover_state(3.0, 1.0, -1.0)
        ph.on_ground = ph.landed = False
        fc.armed, fc.left_ground = True, True
        fc.mode = "HOLD"
        fc._active = None
        got = []
        orig = fc._fly
        fc._fly = lambda st: got.append((list(st.model_view()), st.omega_rel_rad_s, st.t_s, orig(st))) or got[-1][3]
        for _ in range(60):
            v.advance_period()
        assert len(got) >= 50
        mirror = make_controller(name, v.params.airframe, None if name == "pid" else v.params.gains, fc.rate_hz)
        x0, _, t0, _ = got[0]
        ref = Reference((1.0, -1.0, 3.0), yaw_rad=0.0)
        mirror.reset(VehicleState.from_model(x0, t0), ref)
        c = coefficients(v.params.airframe)
        for x, om, t, cmd in got:
            mine, w = loop.control_step(mirror, x, ref, t, om, c)
            assert mine == cmd
            assert w == loop.allocate(cmd, c)
    finally:
        v.close()
