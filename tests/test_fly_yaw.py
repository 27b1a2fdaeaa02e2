"""A yaw step through a real inner loop (issue 14): `quadlink fly --yaw 90` against the bundled vehicle with
ArduPilot's own inner loop (AC_AttitudeControl input shaping, ATC_ACCEL_Y_MAX, AP_MotorsMatrix's yaw headroom),
two real processes over loopback UDP, lockstep (judged in vehicle time).

The NED (10, -10, -10) step with a 90-degree turn, attitude output: overshoot <= 5 % and settling <= 1.6 x the
offline closed loop of the same step on every axis, landed and disarmed (testkit/flightmatrix.py). Before the
heading was shaped (quadlink/offboard/yaw.py) the turn took ~0.5 s at ArduPilot's limits during the climb, its
yaw torque came out of the collective thrust, and x / y settled 1.88 / 1.90 x offline (1.64 / 1.66 x with the
shaping switched off on a later tree); shaped: 1.29-1.37 / 1.30-1.40 x.
"""
from __future__ import annotations

import math

from testkit import flightmatrix as fm


def test_yaw_step_through_ardupilots_inner_loop(tmp_path):
    case = fm.Case("ardupilot", "attitude", "10,-10,-10@90")
    o = fm.judge(fm.run_case(case, tmp_path / "flight"))
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    link = o.metrics["link"]
    assert link["control_clock"] == "frames" and link["inner_response"]["kind"] == "ardupilot"
    lim = link["yaw_limits"]
    assert 0.0 < lim["accel_rad_s2"] <= math.radians(270.0)       # never more than ATC_ACCEL_Y_MAX's default
    # the heading arrived: the vehicle's final yaw is the target (NED 90 deg = paper -90 deg)
    import numpy as np
    z = np.load(tmp_path / "flight" / "internals.npz")
    cols = list(z["columns"])
    log = z["log"]
    psi = log[:, cols.index("psi")]
    phase = log[:, cols.index("phase")]
    from quadlink.offboard.loop import PHASE_CODE
    hold = psi[phase == PHASE_CODE["hold"]]
    assert hold.size and abs(math.degrees(hold[-1]) + 90.0) < 2.0, math.degrees(hold[-1])
