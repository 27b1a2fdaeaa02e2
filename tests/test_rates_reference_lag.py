"""The rates output's reference timing is the lag the vehicle really has (quadlink/offboard/inner.py reference_lag_s):
judged on a flight, in vehicle time (lockstep), by physics -- the vehicle's horizontal acceleration must follow the
acceleration of the reference its feedback tracks (the reference delayed by the modelled lag) with no lead or lag.

quadlink feeds the reference's acceleration forward undelayed and delays the reference the feedback tracks by the
modelled lag L, so that the acceleration the vehicle reaches L later is the reference's of then. With the rates
output the command's own rates are fed forward: the vehicle follows the filtered command through its rate loop
alone, L = command filter + tau_rate (0.148 s on PX4). Until session 9 L also held 1 / k_att (0.302 s): the vehicle's
acceleration then led its delayed reference's by 0.10-0.15 s on these steps, the feedback held it back, and the step
ended on a tail (PX4 rates (3, -2, -4) x 1.39 x offline, 1.28 x with the lag it has; docs/flying-real-vehicles.md 11).
A mutation that puts 1 / k_att back into the reference's lag fails PX4's alignment (-112..-116 ms measured;
ArduPilot's -28..-32 ms, within the bound: its rate input shaping lags more, +24..+28 ms with the lag it has).

Judged from the moment the vertical reference stops accelerating upward (its climb's first ~1.1 s excluded): there the
freeze guard holds the lift-off tilt-up (offboard/heldrates.py _excess_rate_bound: a tilt rate held through a 0.6 s
freeze from the ground carried the vehicle 1.6-6.1 m off the path), so the vehicle tilts later than its reference on
purpose: over the whole step +72 / +96 ms (PX4 / ArduPilot), after that window -16..-20 ms (before the bound -24..-28).
The 1 / k_att mutation moves it to -224 ms there (PX4 and ArduPilot alike; over the whole step ArduPilot's -4 ms).

Flown without the rates output's default climb profile (`--no-freeze-climb-profile`, offboard/climbhold.py, session 18):
the profile caps the climb's speed, so the vertical reference stops accelerating ~0.1 s earlier (1.02-1.03 s after the
step against 1.11-1.12 s) and the judged window starts inside the lift-off hold; there the shift reads +36 / +40 ms
(PX4 x / y) and +56 / +60 ms (ArduPilot) against -32 / -28 ms without it (lockstep, 683384f). What this test judges is
the reference's lag model, which the profile does not change; the shift with the profile is an open item of issue 14."""
from __future__ import annotations

import numpy as np
import pytest

from testkit import flightmatrix as fm

ALIGN_S = 0.06         # |shift| of the vehicle's acceleration against its delayed reference's (PX4 before: 0.11 s)


def _shift_s(t, a_vehicle, a_ref) -> float:
    """The delay d (s) minimising the mean square of a_vehicle(t) - a_ref(t - d): > 0 the vehicle lags."""
    best = min((float(np.mean((a_vehicle - np.interp(t - d, t, a_ref)) ** 2)), d) for d in np.arange(-0.3, 0.3, 0.004))
    return best[1]


def _smooth(x, n=10):
    return np.convolve(x, np.ones(n) / n, mode="same")


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_rates_vehicle_acceleration_follows_its_delayed_reference(tmp_path, autopilot):
    case = fm.Case(autopilot, "rates", "3,-2,-4", fly_args=("--no-plots", "--no-freeze-climb-profile"))
    o = fm.judge(fm.run_case(case, tmp_path / "flight"))
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    link = o.metrics["link"]
    resp = link["inner_response"]
    # the reference's lag is the command filter + the rate loop; the freeze guard's reaction adds 1 / k_att
    assert link["reference_lag_s"] == pytest.approx(2.0 / 25.0 + resp["tau_rate_s"], abs=0.005)
    assert link["reaction_lag_s"] > link["reference_lag_s"] + 0.1
    z = np.load(tmp_path / "flight" / "internals.npz")
    log, cols, t0 = z["log"], list(z["columns"]), float(z["t_step_s"])
    t = log[:, 0]
    keep = t >= t0
    t = t[keep]
    dt = float(np.median(np.diff(t)))
    # where the climb's reference stops accelerating upward (the freeze guard's lift-off window ends before: the bound
    # acts while the undelayed z acceleration is > 0, this is the delayed reference's)
    a_z = _smooth(np.gradient(np.gradient(log[keep, cols.index("zr")], dt), dt))
    i0 = int(np.argmax(a_z > 0.5))
    i1 = i0 + int(np.argmax(a_z[i0:] <= 0.0))
    assert 0.5 < t[i1] - t0 < 2.0                           # a climb of 4 m: its acceleration phase
    after = t >= t[i1]
    for ax in ("x", "y"):
        r = log[keep, cols.index(ax + "r")]                 # the reference the feedback tracks (delayed)
        a_ref = _smooth(np.gradient(np.gradient(r, dt), dt))
        a_veh = _smooth(np.gradient(log[keep, cols.index("v" + ax)], dt))
        assert abs(_shift_s(t[after], a_veh[after], a_ref[after])) <= ALIGN_S, ax
