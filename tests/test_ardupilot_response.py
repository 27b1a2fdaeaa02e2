"""quadlink's model of ArduPilot's attitude response (quadlink/offboard/inner.py response_from_params): with the
rate feed-forward (ATC_RATE_FF_ENAB) the attitude target follows the input through
sqrt_controller(error, 1 / ATC_INPUT_TC, ATC_ACCEL_R_MAX), linear -- a first-order lag of ATC_INPUT_TC -- below its
linear_dist ATC_ACCEL_R_MAX ATC_INPUT_TC^2, and the vehicle flies the target. Before, the model said
ATC_INPUT_TC + 1 / (4 ATC_ANG_RLL_P) + sqrt(0.3 rad / ATC_ACCEL_R_MAX) = 0.33 s for a step's tilt changes where the
bundled ArduPilot responds in 0.15-0.16 s (as PX4's 0.15 s): quadlink delayed its x/y reference by 0.41 s instead
of 0.23 s, cut the x/y gains to 0.71 instead of 0.86 and its freeze guard counted on a 0.43 s reaction: ArduPilot
attitude (3, -2, -4) settled x/y 1.65 x offline (docs/history/flying-real-vehicles-sessions.md 11.6)."""
from __future__ import annotations

import math

import pytest

from quadlink.core.params import load_airframe
from quadlink.offboard import inner
from testkit import flightmatrix as fm

AF = load_airframe()


def test_time_constant_is_the_input_shaping_one_in_its_linear_region():
    r = inner.response_from_params("ardupilot", {"ATC_INPUT_TC": 0.2, "ATC_ANG_RLL_P": 9.0}, AF)
    assert r.tau_att_s == pytest.approx(0.2)                    # not + 1 / (4 ATC_ANG_RLL_P)
    assert r.extra_large_s == 0.0                               # 0.3 rad < 19.2 rad/s^2 x 0.2^2 = 0.77 rad
    # a low acceleration limit: the step's tilt change leaves the linear region (lin = 0.35 x 0.15^2 = 7.9 mrad)
    slow = inner.response_from_params("ardupilot", {"ATC_ACCEL_R_MAX": 2000.0}, AF)
    acc = math.radians(20.0)
    assert slow.extra_large_s == pytest.approx(math.sqrt((inner.LARGE_TILT_RAD - acc * 0.15 ** 2) / acc))
    # without the feed-forward the angle P alone closes the loop
    no_ff = inner.response_from_params("ardupilot", {"ATC_RATE_FF_ENAB": 0.0, "ATC_ANG_RLL_P": 4.5}, AF)
    assert no_ff.tau_att_s == pytest.approx(1.0 / 4.5) and no_ff.extra_large_s == 0.0


def test_measured_lag_matches_the_model(tmp_path):
    """Lockstep (vehicle time): the bundled ArduPilot attitude (3, -2, -4) step passes the issue's judge (x/y 1.65 x
    offline with the old model: fails), and the vehicle's roll/pitch follow quadlink's filtered attitude command
    with the modelled lag: the delay that best aligns them is within 0.05 s of tau_att (0.15 s; 0.33 s before)."""
    import numpy as np
    case = fm.Case("ardupilot", "attitude", "3,-2,-4", fly_args=("--no-plots",))
    o = fm.judge(fm.run_case(case, tmp_path / "flight"))
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    tau = o.metrics["link"]["inner_response"]["tau_att_s"]
    z = np.load(tmp_path / "flight" / "internals.npz")
    log, cols, t0 = z["log"], list(z["columns"]), float(z["t_step_s"])
    t = log[:, 0]
    keep = (t > t0 + 0.6) & (t < t0 + 4.0)                     # airborne, the tilt moving
    dt = float(np.median(np.diff(t[keep])))
    for a in ("phi", "theta"):
        ref, meas = log[keep, cols.index(a + "_ref")], log[keep, cols.index(a)]
        err = [np.sqrt(np.mean((ref[:ref.size - k] - meas[k:]) ** 2)) for k in range(100)]
        assert abs(int(np.argmin(err)) * dt - tau) < 0.05, (a, int(np.argmin(err)) * dt, tau)


def test_rates_output_lag_is_the_rate_loop_alone():
    """With the rates output quadlink sends the filtered command's own rates plus k_att x the error: the vehicle
    follows the command through the rate loop alone, so the lag the x/y gains keep their phase margin against and
    the reference's timing (large=True) are the command filter + tau_rate (they were + 1 / k_att too: 0.30 s for PX4
    where 0.02-0.04 s is measured near the target); k_att does not enter. The freeze guard's reaction lag keeps
    1 / k_att (inner.reaction_lag_s: the tilt error a held rate left decays at k_att); the attitude output's is its
    reference lag."""
    f = 2.0 / 25.0
    for model in ("px4", "ardupilot"):
        r = inner.response_from_params(model, {}, AF)
        for k_att in (3.0, 6.5):
            assert inner.reference_lag_s(r, "rates", 25.0, k_att) == pytest.approx(f + r.tau_rate_s)
            assert inner.reference_lag_s(r, "rates", 25.0, k_att, large=True) == pytest.approx(
                f + r.tau_rate_s + r.extra_large_s)
            assert inner.reaction_lag_s(r, "rates", 25.0, k_att) == pytest.approx(
                f + 1.0 / k_att + r.tau_rate_s + r.extra_large_s)
            assert inner.reaction_lag_s(r, "attitude", 25.0, k_att) == pytest.approx(
                inner.reference_lag_s(r, "attitude", 25.0, k_att, large=True))


def test_rates_yaw_step_settles(tmp_path):
    """Lockstep (vehicle time): the ArduPilot rates (2, 0, -2) @ 90 deg step, one of the issue's, passes the judge
    (x 1.64 x offline with the 1 / k_att small-signal lag: fails; 1.55 x now), and the attitude follows the
    filtered command within tau_rate + 0.05 s."""
    import numpy as np
    case = fm.Case("ardupilot", "rates", "2,0,-2@90", fly_args=("--no-plots",))
    o = fm.judge(fm.run_case(case, tmp_path / "flight"))
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    assert o.metrics["link"]["xy_gain_scale"] > 0.8                     # 0.73 with the 1 / k_att lag
    tau_rate = o.metrics["link"]["inner_response"]["tau_rate_s"]
    z = np.load(tmp_path / "flight" / "internals.npz")
    log, cols, t0 = z["log"], list(z["columns"]), float(z["t_step_s"])
    t = log[:, 0]
    keep = (t > t0 + 0.6) & (t < t0 + 4.0)
    dt = float(np.median(np.diff(t[keep])))
    ref, meas = log[keep, cols.index("phi_ref")], log[keep, cols.index("phi")]
    err = [np.sqrt(np.mean((ref[:ref.size - k] - meas[k:]) ** 2)) for k in range(100)]
    assert int(np.argmin(err)) * dt <= tau_rate + 0.05
