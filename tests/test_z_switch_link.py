"""The z loop within what the link's sampling allows (offboard/compensate.z_switch_for_link, vehiclefit.z_switch_for_lag):
on a real link (wall clock) telemetry every T_s > the control period, the z boundary layer's slope K is bounded by
K (tau_motor + T_s - dt) <= 2, as it is by the motors' lag alone. Physics: the z sliding variable inside the boundary
layer, s' = a, a' = (-K s_held - a) / tau_motor, s_held = s at the last sample (a sample-and-hold every T_s), after a
unit correction; the overshoot is the damping left. Measured on the slow link (50 Hz + 20 ms each way, real time):
robust_inner's K = 92 /s limit-cycled the hold's thrust setpoint at 12.5 Hz (0.34 <-> 0.59, high-pass RMS 0.10; lockstep
0.002), K <= 50 did not (0.005-0.007), settling unchanged (docs/offboard-loop.md 10.3). How the interval is measured,
load-independent: tests/test_link_interval.py."""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from quadlink.core.params import load_gains
from quadlink.offboard import compensate, vehiclefit
from zloop import z_loop_through_the_predictor

TAU_MOTOR_S = 0.02      # the OS4's plant motors (sim_vehicle SIM_MOT_TC)
DT_S = 1.0 / 250.0


def _overshoot(k_1_s: float, ts_s: float, tau_s: float = TAU_MOTOR_S, t_s: float = 1.0, h: float = 2e-4) -> float:
    """Largest excursion of s past 0 after s(0) = 1, a(0) = 0, the feedback on s sampled and held every ts_s."""
    s, a, held, t_next, worst = 1.0, 0.0, 1.0, 0.0, 0.0
    for i in range(int(t_s / h)):
        if i * h >= t_next - 1e-12:
            held, t_next = s, t_next + ts_s
        a += (-k_1_s * held - a) * h / tau_s
        s += a * h
        worst = max(worst, -s)
    return worst


def _flight(gains, rate_inv=None, output="rates", rtt_s=None):
    said = []
    f = SimpleNamespace(cfg=SimpleNamespace(output=output, rate_hz=250.0), rate_inv=rate_inv,
                        ctl=SimpleNamespace(gains=gains), thrust_lag=(TAU_MOTOR_S, "SIM_MOT_TC"), z_switch_from=None,
                        link_sample_interval_s=None, say=said.append,
                        guard=None if rtt_s is None else SimpleNamespace(rtt_s=rtt_s))
    return f, said


def _slope(g) -> float:
    return g.k_switch_z_m_s2 / g.boundary_layer + g.k_linear_z_1_s


@pytest.mark.parametrize("ts_s", [0.02, 1.0 / 30.0])
def test_slow_telemetry_lowers_the_z_slope_and_keeps_the_loop_damped(ts_s):
    g = load_gains("robust_inner")
    k0 = _slope(g)
    assert _overshoot(k0, ts_s) > 0.75                       # as it was: all but undamped (the 12.5 Hz cycle)
    f, said = _flight(g)
    compensate.z_switch_for_link(f, ts_s)
    k = _slope(f.ctl.gains)
    assert k * (TAU_MOTOR_S + ts_s - DT_S) == pytest.approx(vehiclefit.Z_SLOPE_LAG_MAX, rel=1e-6)
    assert f.z_switch_from == pytest.approx(g.k_switch_z_m_s2)
    assert f.link_sample_interval_s == pytest.approx(ts_s)
    assert _overshoot(k, ts_s) < 0.6                         # the damping the motors' bound alone keeps (< 0.6)
    assert said and "telemetry every" in said[0]


@pytest.mark.parametrize("rtt_s", [0.04, 0.08])
def test_a_long_round_trip_lowers_the_z_slope_and_keeps_the_loop_smooth_behind_a_wrong_motor_model(rtt_s):
    """250 Hz telemetry, 20 / 40 ms each way: the round trip beyond two control periods counts as lag. The predictor
    bridges the round trip with its model of the motors; a vehicle whose motors are twice as fast or as slow as that
    model (10 / 40 ms against 20 ms) rings or limit-cycles behind it at the lockstep slope (92 /s), and not at the
    bounded one (the loop of tests/zloop.py through the real Predictor). Flown (real time, PX4 and ArduPilot, both
    outputs, (3, -2, -4)): thrust high-pass RMS 0.009-0.072 -> 0.002-0.012 (docs/offboard-loop.md 10.3)."""
    g = load_gains("robust_inner")
    d = rtt_s - 2 * DT_S
    f, said = _flight(g, rtt_s=rtt_s)
    compensate.z_switch_for_link(f, DT_S)
    k = _slope(f.ctl.gains)
    assert k * (TAU_MOTOR_S + d) == pytest.approx(vehiclefit.Z_SLOPE_LAG_MAX, rel=1e-6)
    assert f.link_rtt_s == rtt_s and said and "round trip" in said[0]
    worst_lockstep = max(z_loop_through_the_predictor(_slope(g), rtt_s, tau, tau_model_s=TAU_MOTOR_S)[0]
                         for tau in (0.01, 0.04))
    worst_bounded = max(z_loop_through_the_predictor(k, rtt_s, tau, tau_model_s=TAU_MOTOR_S)[0] for tau in (0.01, 0.04))
    assert worst_lockstep > 0.2 and worst_bounded < 1e-3, (worst_lockstep, worst_bounded)      # thrust RMS [N]


def test_a_loopback_round_trip_keeps_the_slope():
    """1-8 ms (two control periods) is the lockstep loop's own round trip: the gains stay the lockstep ones."""
    g = load_gains("robust_inner")
    for rtt in (0.001, 0.003, 2 * DT_S):
        f, said = _flight(g, rtt_s=rtt)
        compensate.z_switch_for_link(f, DT_S)
        assert f.ctl.gains is g and not said


def test_telemetry_at_the_control_rate_changes_nothing():
    g = load_gains("robust_inner")
    f, said = _flight(g)
    compensate.z_switch_for_link(f, DT_S)
    assert f.ctl.gains is g and f.z_switch_from is None and not said
    assert _overshoot(_slope(g), DT_S) < 0.6


@pytest.mark.parametrize("kw", [{"output": "actuator"}, {"rate_inv": object()}])
def test_not_for_the_actuator_output_nor_a_known_rate_loop(kw):
    g = load_gains("robust_inner")
    f, _ = _flight(g, **kw)
    compensate.z_switch_for_link(f, 0.02)
    assert f.ctl.gains is g


def test_a_link_already_bounded_by_its_motors_keeps_the_first_value():
    g = load_gains("robust_inner")
    f, _ = _flight(g)
    f.z_switch_from = 9.9                                   # configure lowered it already (a slow motor)
    compensate.z_switch_for_link(f, 0.02)
    assert f.z_switch_from == 9.9 and math.isfinite(f.ctl.gains.k_switch_z_m_s2)


def test_a_lossy_250_hz_link_keeps_the_slope():
    # tests/test_faults.py's 20 %-loss flight: 250 Hz telemetry, a sample every 5 ms on average (1 ms beyond the
    # control period): K (tau + 1 ms) stays under the bound, so its gains are the lockstep ones, whatever the load
    g = load_gains("robust_inner")
    f, said = _flight(g)
    compensate.z_switch_for_link(f, 0.005)
    assert f.ctl.gains is g and f.z_switch_from is None and not said
    assert f.link_sample_interval_s == pytest.approx(0.005)
    assert _slope(g) * (TAU_MOTOR_S + 0.005 - DT_S) < vehiclefit.Z_SLOPE_LAG_MAX
