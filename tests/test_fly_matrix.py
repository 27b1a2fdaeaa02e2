"""A representative subset of the flight matrix of issue 14 (bench/matrix.py runs all of it): `quadlink fly`
against the bundled vehicle with the autopilots' own inner loops, two real processes over loopback UDP.

Judged as the issue asks (testkit/flightmatrix.py): overshoot <= 5 % on every moving axis and settling <= 1.6 x
the offline closed loop of the same step (lockstep: vehicle time, so the machine's load does not enter), landed
and disarmed; a 0.6 s SIGSTOP of quadlink in the middle of the 10 m step ends within 1 m of the path the same case
flies without the freeze (real time; 0.36 m at load 10); 50 Hz telemetry with 20 ms each
way; a hover throttle 20 % off still converges without overshoot.
"""
from __future__ import annotations

import pytest

from testkit import flightmatrix as fm

# the third lockstep step, (px4, rates, 10,-10,-10), is test_fly's px4-rates flight (the same flight): judged there by
# the same criteria (test_fly._assert_passes_the_matrix_judge) instead of being flown twice
LOCKSTEP = [("px4", "attitude", "3,-2,-4"), ("ardupilot", "attitude", "0,0,-5")]
NO_PLOTS = ("--no-plots",)      # judged on metrics.json and internals.npz; the figures cost ~1.3 s of CPU a flight


def _fly(tmp_path, case: fm.Case, **judge_kw) -> fm.Outcome:
    o = fm.judge(fm.run_case(case, tmp_path / "flight"), **judge_kw)
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    return o


@pytest.mark.parametrize("autopilot,output,step", LOCKSTEP)
def test_step_with_the_autopilots_inner_loop(tmp_path, autopilot, output, step):
    o = _fly(tmp_path, fm.Case(autopilot, output, step, fly_args=NO_PLOTS))
    assert o.metrics["link"]["control_clock"] == "frames"
    assert o.metrics["link"]["inner_response"]["kind"] == autopilot
    # smooth on real motors: the switching of the loops that act flips a few times per second, not ~248
    assert o.metrics["max_flips_per_s"] < 25.0


def test_long_diagonal_rates_step(tmp_path):
    """A step no issue lists, on the rates output: NED (-7, 3, -2). The freeze guard capped the x/y reference at the
    speed that may be coasted for a freeze also while it already braked: x/y 1.62 x offline (b2026ba); the cap now
    counts the reference's own braking (offboard/freeze.py; docs/history/flying-real-vehicles-sessions.md 11.9)."""
    _fly(tmp_path, fm.Case("px4", "rates", "-7,3,-2", fly_args=NO_PLOTS))


def test_freeze_in_vehicle_time_ends_on_the_path(tmp_path):
    """A 0.6 s freeze of the controller in *vehicle* time mid-way through ArduPilot's rates 10 m step (lockstep:
    testkit/vfreeze.py holds the last setpoint for 0.6 s of the vehicle's clock, then resumes as after a stall), so
    the figure does not depend on the machine's load: within 1 m of the path the same case flies without it."""
    o = _fly(tmp_path, fm.Case("ardupilot", "rates", "10,-10,-10", "vfreeze:0.6@0.5", fly_args=NO_PLOTS))
    link = o.metrics["link"]
    assert link["control_clock"] == "frames" and link["stalls"] == 1 and 0.59 < link["max_stall_s"] < 0.62
    assert link["freeze_recovery_ticks"] > 0


@pytest.mark.realtime
def test_freeze_of_quadlink_mid_step_ends_on_the_path(tmp_path):
    """Mid-way through the 10 m step; judged against the path the same case flies without the freeze (its lockstep
    flight). The autopilot holds the last setpoint for the whole freeze: quadlink's freeze guard keeps it safe to
    hold (offboard/freeze.py; a freeze in a climb: tests/test_lockstep_freeze.py; docs/flying-real-vehicles.md
    §11.2)."""
    o = _fly(tmp_path, fm.Case("px4", "attitude", "10,-10,-10", "stall:0.6@0.5", fly_args=NO_PLOTS))
    link = o.metrics["link"]
    assert link["control_clock"] == "wall" and link["stalls"] >= 1 and link["max_stall_s"] >= 0.5


@pytest.mark.realtime
def test_slow_telemetry_with_latency(tmp_path):
    o = _fly(tmp_path, fm.Case("px4", "attitude", "3,-2,-4", "slow", fly_args=NO_PLOTS))
    assert o.metrics["link"]["control_clock"] == "wall"


def test_wrong_hover_throttle_still_converges_without_overshoot(tmp_path):
    """MPC_THR_HOVER overridden 20 % high: the in-flight thrust-scale estimate takes it up."""
    o = _fly(tmp_path, fm.Case("px4", "attitude", "3,-2,-4", fly_args=("--hover-throttle", "0.597", *NO_PLOTS)),
             max_settling_ratio=2.0)
    assert 1.1 < o.metrics["link"]["thrust_scale_estimate"] < 1.3      # 0.597 / 0.497: 20 % more force per unit
