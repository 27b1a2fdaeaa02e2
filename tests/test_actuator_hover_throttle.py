"""`quadlink fly --output actuator --hover-throttle H` acts on the actuator output's throttle channel (issue 10: a hover
throttle wrong by +-20 % on the bundled vehicle still converges with overshoot <= 5 %).

SET_ACTUATOR_CONTROL_TARGET's controls[3] is the same normalized collective as SET_ATTITUDE_TARGET.thrust (PX4 <= 1.13),
so a hover throttle the user gives means throttle = U1 / T_max with T_max = m g / H, as on the attitude/rates outputs.
Before, the option was silently unused on this output (the +-20 % flights were identical). Lockstep over real UDP
between a sim-vehicle process and a quadlink process; judged in vehicle time by the flight matrix's criteria.
"""
from __future__ import annotations

import numpy as np
import pytest

from quadlink.core.params import load_airframe
from testkit import flightmatrix as fm

NO_PLOTS = ("--no-plots",)


@pytest.mark.parametrize("hover", [0.398, 0.597])       # -20 %, +20 %
def test_actuator_output_honours_a_wrong_hover_throttle_and_still_converges(tmp_path, hover):
    case = fm.Case("px4", "actuator", "3,-2,-4", fly_args=("--hover-throttle", f"{hover}", *NO_PLOTS))
    o = fm.judge(fm.run_case(case, tmp_path / "flight"), max_settling_ratio=2.0)
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    said = (tmp_path / "flight" / "fly.stderr").read_text(errors="replace")
    assert f"thrust scaling: --hover-throttle = {hover:.4f}" in said
    # every unclipped tick sent throttle = U1 / T_max with T_max = m g / H (the option acts): the ratio is H / (m g),
    # not the airframe's own hover / (m g)
    z = np.load(tmp_path / "flight" / "internals.npz")
    cols = [str(c) for c in z["columns"]]
    log = z["log"]
    u1, thr = log[:, cols.index("U1")], log[:, cols.index("thrust")]
    live = (u1 > 0.5) & (thr > 0.02) & (thr < 0.98)
    assert live.sum() > 100
    weight_N = load_airframe().weight_N
    ratio = float(np.median(thr[live] / u1[live]))
    own = load_airframe().hover_throttle / weight_N
    assert ratio == pytest.approx(hover / weight_N, rel=1e-3), (ratio, hover / weight_N, own)
