"""A heading step commanded from the ground turns only after lift-off (quadlink/offboard/yaw.py hold_heading).

On its skids the vehicle cannot turn: the autopilot's yaw error grows with the shaped turn, its yaw torque
saturates, and its mixer lowers the collective to make room for the yaw (ArduPilot AP_MotorsMatrix's throttle
adjustment). A heavier vehicle (MOT_THST_HOVER 0.62 instead of 0.47: 0.85 kg on the OS4's rotors) with 20 ms motors
then never left the ground on the NED (-4, 5, -1) step with a 60-degree turn: 120 s of vehicle time on the
ground, attitude and rates outputs alike (measured before the hold). The flight here is that case, two real
processes over loopback UDP in lockstep (vehicle time), judged by the flight matrix's criteria except the settling
ratio (the offline reference is the nominal OS4, not this heavier vehicle).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink.offboard.loop import PHASE_CODE
from quadlink.offboard.yaw import YawShaper, hold_heading
from testkit import flightmatrix as fm


class _Ctl:
    def __init__(self, shaper):
        self.filt_psi = shaper


@pytest.mark.unit
def test_a_held_heading_follows_the_measured_one_and_turns_after_release():
    ys = YawShaper(math.radians(120.0), math.radians(60.0), 0.004)
    ys.reset(0.0)
    ctl = _Ctl(ys)
    for k in range(250):                                     # 1 s on the ground, skids creeping 2 deg
        psi = math.radians(2.0) * k / 249
        hold_heading(ctl, True, psi)
        r, v, a = ys.step(math.radians(90.0))
        assert v == 0.0 and a == 0.0 and r == pytest.approx(psi, abs=1e-12)
    hold_heading(ctl, False, math.radians(2.0))              # lift-off: the turn starts from where it is
    r, v, a = ys.step(math.radians(90.0))
    assert r == pytest.approx(math.radians(2.0)) and a > 0.0
    for _ in range(1500):
        r, v, a = ys.step(math.radians(90.0))
    assert r == pytest.approx(math.radians(90.0), abs=1e-6) and abs(v) < 1e-6


@pytest.mark.unit
def test_hold_wraps_the_measured_heading_next_to_the_reference():
    ys = YawShaper(1.0, 1.0, 0.004)
    ys.reset(math.radians(179.0))
    hold_heading(_Ctl(ys), True, math.radians(-179.0))      # 2 deg further, across +-180
    assert ys.r == pytest.approx(math.radians(181.0))


@pytest.mark.process
@pytest.mark.parametrize("output", ["attitude", "rates"])
def test_heavy_ardupilot_vehicle_lifts_off_on_a_turning_step(tmp_path, output):
    af = tmp_path / "heavy.toml"
    from importlib.resources import files
    text = files("quadlink").joinpath("airframes", "os4.toml").read_text()
    text = text.replace("mass_kg = 0.65 ", "mass_kg = 0.85 ").replace("motor_tau_s = 0.0 ", "motor_tau_s = 0.02 ")
    assert "mass_kg = 0.85" in text and "motor_tau_s = 0.02" in text
    af.write_text(text)
    case = fm.Case("ardupilot", output, "-4,5,-1@60", vehicle_args=("--airframe", str(af)), fly_args=("--no-plots",))
    o = fm.judge(fm.run_case(case, tmp_path / "flight", timeout_s=120.0), max_settling_ratio=3.0)
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    z = np.load(tmp_path / "flight" / "internals.npz")
    cols, log = list(z["columns"]), z["log"]
    step = log[log[:, cols.index("phase")] == PHASE_CODE["step"]]
    t, zz, psi = step[:, cols.index("t")], step[:, cols.index("z")], step[:, cols.index("psi")]
    psi_ref = step[:, cols.index("psi_ref")]
    up = np.flatnonzero(zz > zz[0] + 0.05)
    assert up.size, "never lifted off"
    # before lift-off the heading reference is the measured heading: no turn is asked of a vehicle on its skids
    assert np.max(np.abs(psi_ref[:up[0]] - psi[:up[0]])) < math.radians(0.5)
    hold = log[log[:, cols.index("phase")] == PHASE_CODE["hold"]]
    assert abs(math.degrees(hold[-1, cols.index("psi")]) + 60.0) < 2.0     # NED 60 deg = paper -60 deg
    assert t[-1] - t[0] < 10.0
