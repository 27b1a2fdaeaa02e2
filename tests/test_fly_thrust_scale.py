"""One thrust scale, estimated once: a hover throttle 20 % low with fly's hover estimator off, so the eso law's
thrust-scale estimate (kappa_hat) alone takes the error up (docs/control.md 11.6, "the two estimators").

The observer must predict with the thrust that went out, after the freeze guard and the 0..1 clip, and the freeze
guard must limit the acceleration the vehicle really gets (kappa_hat U1 / m). Before both (c94fefc), the guard cut
the U1 raised by 1/kappa_hat back to the model's hover-plus-margin, the observer was told the uncut U1 and read the
missing thrust as an ever weaker vehicle: kappa_hat walked to its bound 0.5, the vehicle hung 0.4 m low with no tilt
authority left and drifted off (PX4: aborted 'diverging' at 49 s; ArduPilot: 127 % overshoot, no settling in 120 s).
Lockstep, judged in vehicle time (testkit/flightmatrix.py): overshoot <= 5 %, landed and disarmed, and settled (issue
10 asks convergence; the bound, 3x offline, only says it settles: measured 1.5x on PX4 attitude, 2.1x on ArduPilot
rates, whose nominal step is already 1.7x; with the hover estimator on, the default, both are faster)."""
from __future__ import annotations

import pytest

from testkit import flightmatrix as fm


@pytest.mark.parametrize("autopilot,output,hover", [("px4", "attitude", "0.398"), ("ardupilot", "rates", "0.339")])
def test_low_hover_throttle_without_the_hover_estimate(tmp_path, autopilot, output, hover):
    extra = ("--param", "GUID_OPTIONS=8") if autopilot == "ardupilot" else ()
    case = fm.Case(autopilot, output, "3,-2,-4",
                   fly_args=("--hover-throttle", hover, "--no-hover-estimate", "--no-plots", *extra))
    o = fm.judge(fm.run_case(case, tmp_path / "flight"), max_settling_ratio=3.0)
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
