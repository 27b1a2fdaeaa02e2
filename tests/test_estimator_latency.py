"""fly --estimator-latency-ms (quadlink/offboard/loop.py): an autopilot whose estimate is older than its message stamps
(sim-vehicle --latency-ms; PX4's EKF2 and ArduPilot's EKF3 publish a delay-compensated state, so the default is 0)
is propagated that much further with the setpoints already sent, lockstep frames too. Real processes over UDP."""
from __future__ import annotations

from testkit import flightmatrix as fm


def test_a_late_estimate_told_to_quadlink_is_propagated(tmp_path):
    """The same vehicle (estimate 30 ms late), nominal (3, -2, -4) PX4 attitude: not told, x settles 1.87 x offline
    (limit 1.6); with fly --estimator-latency-ms 30 each frame is propagated 30 ms with the setpoints sent: 1.21 x
    (session 17; no latency: 1.20 x)."""
    o = fm.judge(fm.run_case(fm.Case("px4", "attitude", "3,-2,-4", vehicle_args=("--latency-ms", "30"),
                                     fly_args=("--no-plots", "--estimator-latency-ms", "30")), tmp_path / "flight"))
    assert o.ok, f"{o.case.name}: {o.failures}\n{o.log_tail}"


def test_a_freeze_after_which_the_late_estimate_limit_cycled_settles_when_told(tmp_path):
    """PX4 attitude (10, -10, -10), estimate 30 ms late, 0.6 s frozen at 0.70 in vehicle time: not told, the altitude
    and x/y loops limit-cycle after the resume and the flight never settles (aborted after 120 s, session 17); told,
    0.09 m off the path and settled."""
    o = fm.judge(fm.run_case(fm.Case("px4", "attitude", "10,-10,-10", "vfreeze:0.6@0.70",
                                     vehicle_args=("--latency-ms", "30"),
                                     fly_args=("--no-plots", "--estimator-latency-ms", "30")), tmp_path / "flight"))
    assert o.ok, f"{o.case.name}: {o.failures}\n{o.log_tail}"
