"""A yaw step through a real inner loop (issue 14): `quadlink fly --yaw 90` against the bundled vehicle with PX4's
own inner loop (mc_att_control's reduced attitude with MC_YAW_WEIGHT, MC_YAW_P, MC_YAWRATE_MAX, the control
allocator's yaw margin), two real processes over loopback UDP, lockstep (judged in vehicle time).

The NED (10, -10, -10) step with a 90-degree turn, attitude output, fly's default gains: overshoot <= 5 % and
settling <= 1.6 x the offline closed loop of the same step on every axis, landed and disarmed, heading reached
(testkit/flightmatrix.py). Without the heading shaping (quadlink/offboard/yaw.py: the install in
compensate.configure and loop's follow_heading switched off) the turn is done in ~0.5 s at the autopilot's limits
during the climb, its yaw torque comes out of the collective thrust, and x / y / z settle 2.13 / 2.15 / 2.16 x
offline (measured on 1c30834's tree); shaped: 1.37 / 1.37 / 1.47 x, the same as the step without the turn.
"""
from __future__ import annotations

import math

import numpy as np

from quadlink.offboard.loop import PHASE_CODE
from testkit import flightmatrix as fm


def test_yaw_step_through_px4s_inner_loop(tmp_path):
    case = fm.Case("px4", "attitude", "10,-10,-10@90", fly_args=("--no-plots",))   # judged on metrics + internals
    o = fm.judge(fm.run_case(case, tmp_path / "flight"))
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    link = o.metrics["link"]
    assert link["control_clock"] == "frames" and link["inner_response"]["kind"] == "px4"
    lim = link["yaw_limits"]
    assert 0.0 < lim["rate_rad_s"] <= math.radians(200.0)        # never beyond MC_YAWRATE_MAX's default
    assert 0.0 < lim["accel_rad_s2"]
    # the heading arrived: the vehicle's yaw at the end of the hold is the target (NED 90 deg = paper -90 deg)
    z = np.load(tmp_path / "flight" / "internals.npz")
    cols, log = list(z["columns"]), z["log"]
    psi = log[:, cols.index("psi")][log[:, cols.index("phase")] == PHASE_CODE["hold"]]
    assert psi.size and abs(math.degrees(psi[-1]) + 90.0) < 2.0, math.degrees(psi[-1])
