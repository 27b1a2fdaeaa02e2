"""RotorPy's other vehicles through their own attitude controller (`sim-vehicle --physics rotorpy --rotorpy-vehicle
NAME`, --output attitude), lockstep over UDP, judged in vehicle time by the issue's RotorPy criterion (overshoot <= 5 %,
settling <= 2 x the vehicle's own offline on every moving axis, landed and disarmed).

The crazyfliebrushless (RotorPy's PD kp 3264 / kd 361.6, thrust-to-weight 3.6, 50 ms motors): quadlink's
attitude-priority ceiling read the PD's lag -- and, on the ground, its attitude, which tracks nothing there -- as a
torque shortage and held the thrust at the ceiling's floor, half the airframe's top, i.e. this vehicle's weight: it sat
2.3-4.6 s on the ground while its references ran away, (3, -2, -4) 3.07 / 3.10 / 4.18 x offline. Behind a vehicle's
own attitude loop the ceiling is off (offboard/compensate.py), as for PX4 and ArduPilot; the z loop's slope is bounded
by the 50 ms motors (vehiclefit.z_switch_for_lag).
"""
from __future__ import annotations

import pytest

pytest.importorskip("rotorpy", reason="RotorPy not installed: pip install 'quadlink[rotorpy]' (in the test extra)")

from testkit import flightmatrix as fm  # noqa: E402


@pytest.mark.slow          # a RotorPy flight (~1 min of CPU): `make check` skips it, `make test` runs it
def test_crazyfliebrushless_attitude_leaves_the_ground_and_settles_within_2x(tmp_path):
    # RotorPy stepped once per control period (--rotorpy-hz 250): the lockstep figures of its 1 kHz to 0.01 x, a
    # quarter of the CPU (at 1 kHz and load 14 this flight took 158 s of wall time); a generous wall timeout
    case = fm.Case("px4", "attitude", "3,-2,-4", vehicle_args=("--physics", "rotorpy", "--rotorpy-vehicle",
                                                                "crazyfliebrushless", "--rotorpy-hz", "250"),
                   fly_args=("--no-plots",))
    o = fm.judge(fm.run_case(case, tmp_path / "flight", timeout_s=600.0), max_settling_ratio=2.0)
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    link = o.metrics["link"]
    assert link["inner_response"]["kind"] == "rotorpy" and link["ground_restarts"] == 0
    assert link["thrust_lag_source"] == "SIM_MOT_TAU" and link["thrust_lag_s"] == pytest.approx(0.05)
    assert link["z_switch_m_s2"] is not None and link["z_switch_m_s2"][1] < link["z_switch_m_s2"][0]
