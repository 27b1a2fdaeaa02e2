"""A climb's braking held through a freeze (quadlink/offboard/heldbrake.py; FreezeGovernor.clamp_command with
climb_brake_cap, heldbrake.climb_brake_cut): the fall it ends in, against a step-by-step integration of the same kinematics, and the cap on
the setpoint sent in the state of the real-time failure (ArduPilot attitude (10, -10, -10), a 0.6 s stall at 0.75:
docs/flying-real-vehicles.md "What fails")."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor
from quadlink.offboard.heldbrake import climb_brake_fall_m, held_climb_brake_max

T, L, B = 0.65, 0.1, 6.0
AF = load_airframe()


def _integrated_fall(a, d, v, dt=1e-5):
    """Hold -a for T, keep the speed for L, brake at +B until the speed is up again: (highest, lowest) heights."""
    z, w, t = 0.0, v, 0.0
    hi = 0.0
    while t < T:
        z += w * dt - 0.5 * a * dt * dt
        w -= a * dt
        t += dt
        hi = max(hi, z)
    z += w * L
    lo = z
    while w < 0.0:
        z += w * dt + 0.5 * B * dt * dt
        w += B * dt
        lo = min(lo, z)
    return hi, min(lo, z)


@pytest.mark.parametrize("a, d, v", [(5.56, 0.58, 2.41), (9.0, 0.58, 2.41), (4.0, 0.2, 1.5), (7.0, 1.6, 4.0),
                                     (3.0, 0.0, 0.0), (8.0, 0.05, 0.5)])
def test_the_fall_is_the_integrated_kinematics(a, d, v):
    hi, lo = _integrated_fall(a, d, v)
    assert v * T - 0.5 * a * T * T < 0.0 or a * T > v     # every case reverses the climb within the hold
    want = max(d - hi, 0.0) + (hi - lo)
    assert climb_brake_fall_m(a, d, v, T, L, B) == pytest.approx(want, abs=2e-4)


def test_a_hold_that_ends_still_climbing_does_not_fall():
    assert climb_brake_fall_m(3.0, 2.0, 2.5, T, L, B) == 0.0       # 3 x 0.65 < 2.5: still climbing at the resume
    assert climb_brake_fall_m(0.0, 2.0, 2.5, T, L, B) == 0.0


def test_from_rest_at_the_target_the_closed_form():
    a = 4.0
    u = a * T
    assert climb_brake_fall_m(a, 0.0, 0.0, T, L, B) == pytest.approx(0.5 * a * T * T + u * L + u * u / (2 * B))


@pytest.mark.parametrize("d, v", [(0.58, 2.41), (0.38, 1.76), (0.2, 1.5), (1.6, 4.0), (0.02, 0.5)])
def test_the_largest_held_braking_is_on_the_margin(d, v):
    a = held_climb_brake_max(d, v, T, L, B, 0.5, 0.9 * 9.81)
    assert 0.0 < a < 0.9 * 9.81
    assert climb_brake_fall_m(a, d, v, T, L, B) == pytest.approx(0.5, abs=1e-6)
    assert climb_brake_fall_m(a * 1.01, d, v, T, L, B) > 0.5


def test_the_failure_state_allows_about_the_plans_braking_not_more():
    """0.58 m below the target at 2.41 m/s: the plan's 5.56 m/s^2 may be held (0.43 m), the ~9 m/s^2 the altitude
    loop asked may not (2.2 m)."""
    assert climb_brake_fall_m(5.56, 0.58, 2.41, T, L, B) < 0.5 < climb_brake_fall_m(9.0, 0.58, 2.41, T, L, B)
    assert 5.56 < held_climb_brake_max(0.58, 2.41, T, L, B, 0.5, 9.0) < 6.0


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_bad_parameters_are_named(bad):
    with pytest.raises(ValueError, match="hold_s"):
        held_climb_brake_max(0.5, 2.0, bad, L, B, 0.5, 9.0)
    with pytest.raises(ValueError, match="b_up_m_s2"):
        held_climb_brake_max(0.5, 2.0, T, L, bad, 0.5, 9.0)


def _guard(st, cap):
    ctl = SMCController(AF, load_gains("robust_inner"), 250.0, output="attitude")
    ctl.start(st, (10.0, 10.0, 10.0), 0.0)
    gov = FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.254, tilt_max_rad=math.radians(35.0),
                         climb_brake_cap=cap)
    gov.apply(ctl)
    return ctl, gov


def _state(z, vz, x=6.89, vx=2.82, y=6.89, vy=2.82):
    st = [0.0] * 12
    st[6], st[7], st[8], st[9], st[10], st[11] = z, vz, x, vx, y, vy
    return st


def _fz(phi, theta, u1):
    return u1 / AF.mass_kg * math.cos(phi) * math.cos(theta)


def test_the_clamp_cuts_the_feedbacks_braking_to_what_may_be_held():
    st = _state(9.42, 2.41)
    phi, theta, u1 = 0.10, -0.10, 0.36                       # what the altitude loop asked: ~free fall
    ctl, off = _guard(st, False)
    assert off.clamp_command(ctl, st, phi, theta, u1) == (phi, theta, u1)   # without the cap: braking never cut
    ctl, gov = _guard(st, True)
    ph_c, th_c, u1_c = gov.clamp_command(ctl, st, phi, theta, u1)
    g = ctl.c.gravity_m_s2
    brake = g - _fz(ph_c, th_c, u1_c)
    a_max = held_climb_brake_max(0.58, 2.41, gov.T, gov.lag_z_s, gov.z_phys[0], 0.5, 0.9 * g)
    assert brake == pytest.approx(max(a_max, gov.z0[1]), rel=1e-9)
    assert (ph_c, th_c) == pytest.approx((phi, theta))       # the attitude asked is kept
    assert gov.n_cmd_limited == 1


def test_the_plans_own_braking_is_never_cut():
    """Near the top at 1.5 m/s the plan's braking would itself fall 1 m if held (closed form above): the cap does
    not go below it (a cap at the plan slowed every climb, session 16)."""
    st = _state(9.8, 1.5)
    ctl, gov = _guard(st, True)
    g = ctl.c.gravity_m_s2
    plan = gov.z0[1]
    u1 = AF.mass_kg * (g - plan)                             # exactly the plan's braking, level
    assert gov.clamp_command(ctl, st, 0.0, 0.0, u1) == (0.0, 0.0, u1)
    ph, th, u1_c = gov.clamp_command(ctl, st, 0.0, 0.0, 0.5 * u1)
    assert g - _fz(ph, th, u1_c) == pytest.approx(plan, rel=1e-9)


@pytest.mark.parametrize("z, vz", [(10.3, 0.5), (9.0, -1.0)])
def test_no_cap_past_the_target_or_while_falling(z, vz):
    st = _state(z, vz)
    ctl, gov = _guard(st, True)
    ctl2, off = _guard(st, False)
    assert gov.clamp_command(ctl, st, 0.0, 0.0, 0.3) == off.clamp_command(ctl2, st, 0.0, 0.0, 0.3)


def test_a_recovery_brakes_as_the_guard_plans_it():
    """After a resume the z guard's own (boosted) braking governs (freeze.py _z_limit): the cap stays out."""
    st = _state(9.42, 2.41)
    ctl, gov = _guard(st, True)
    gov.recovering = True
    ctl2, off = _guard(st, False)
    off.recovering = True
    assert gov.clamp_command(ctl, st, 0.1, -0.1, 0.36) == off.clamp_command(ctl2, st, 0.1, -0.1, 0.36)


def test_a_freeze_at_the_top_of_a_climb_with_estimator_latency_ends_on_the_path(tmp_path):
    """ArduPilot attitude (10, -10, -10), the vehicle's estimate 30 ms late (sim-vehicle --latency-ms 30), 0.6 s frozen
    at 0.76 of the offline settling in vehicle time (lockstep, real UDP): the altitude loop, behind the delayed state,
    asks nearly no thrust at the onset of the climb's braking; held, that fell 1.75 m off the path (1.79 m; PX4 2.53 m
    at 0.76, 2.04 m at 0.72, session 17). With the cap: 0.71 m."""
    from testkit import flightmatrix as fm
    o = fm.judge(fm.run_case(fm.Case("ardupilot", "attitude", "10,-10,-10", "vfreeze:0.6@0.76",
                                     vehicle_args=("--latency-ms", "30"), fly_args=("--no-plots",)),
                             tmp_path / "flight"))
    assert o.ok, f"{o.case.name}: {o.failures}\n{o.log_tail}"
    assert o.metrics["link"]["stalls"] == 1 and o.metrics["link"]["freeze_command_limited_ticks"] > 0
