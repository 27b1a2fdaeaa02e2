"""ArduPilot's rate input integrates the rates into its attitude target: on a vehicle with little thrust headroom
the heading does not swing through the reference in a climb at full thrust, and a turn costs the step no settling
(quadlink/offboard/yaw.py, "Rates output to an autopilot that integrates them").

The vehicle: 0.85 kg on the OS4's rotors (ArduPilot MOT_THST_HOVER 0.62 instead of 0.47, thrust-to-weight 1.54),
20 ms motors, linear drag 0.1 N s/m, behind the ArduPilot personality (AC_AttitudeControl, AP_MotorsMatrix), flown
with `--output rates`; two real processes (sim_vehicle, quadlink fly) over loopback UDP in lockstep, judged in
vehicle time. Its settling is slower than the nominal OS4's offline from its thrust-to-weight alone, so a turn is
judged against the same step flown without it.
Measured, NED (10, -10, -10)@90: with quadlink's yaw P loop on the measured heading the heading crossed the shaped
reference (by > 1 deg) 6 times in the first 4 s and the yaw rate differed from the one sent by up to 0.79 rad/s;
steering ArduPilot's integrated target (yaw.HeadingTarget): once, 0.45 rad/s.
(2, 0, -2)@90 against (2, 0, -2): x 3.15 / 3.11 s, z 1.91 / 1.91 s; a turn asking for more than the vehicle gives
(yaw.YAW_TORQUE_SHARE 0.08 -> 0.30, then capped by ATC_ACCEL_Y_MAX 270 deg/s^2) fails it: x 3.96 s, z 2.52 s.
"""
from __future__ import annotations

import math
from importlib.resources import files

import numpy as np
import pytest

from quadlink.offboard.loop import PHASE_CODE
from quadlink.offboard.yaw import HeadingTarget, YawShaper, hold_heading, record_sent, target_for, target_offset
from testkit import flightmatrix as fm

HEAVY = (("mass_kg = 0.65 ", "mass_kg = 0.85 "), ("motor_tau_s = 0.0 ", "motor_tau_s = 0.02 "),
         ("linear_drag_N_s_m = 0.0 ", "linear_drag_N_s_m = 0.1 "))
PATH_DEV_MAX_M = 0.05          # the turn's x / z path against the straight step's
CROSS_TRACK_MAX_M = 0.01       # |y| of the 2 m north step while it turns
HEADING_OVERSHOOT_MAX_DEG = 5.0
CROSSINGS_MAX = 2              # heading crossing the shaped reference by > 1 deg, first 4 s of the step
RATE_MISS_MAX_RAD_S = 0.6      # |measured - sent yaw rate| over the same 4 s


def _heavy_airframe(path):
    text = files("quadlink").joinpath("airframes", "os4.toml").read_text()
    for old, new in HEAVY:
        assert old in text, old
        text = text.replace(old, new)
    path.write_text(text)
    return path


def _fly(tmp_path, step: str, airframe):
    case = fm.Case("ardupilot", "rates", step, vehicle_args=("--airframe", str(airframe)), fly_args=("--no-plots",))
    out = tmp_path / step.replace("@", "at").replace(",", "_")
    o = fm.run_case(case, out, timeout_s=120.0)
    assert o.rc == 0 and o.metrics, f"{case.name}: exit {o.rc}\n{o.log_tail}"
    return o, out


def _log(out):
    z = np.load(out / "internals.npz")
    cols, log = list(z["columns"]), z["log"]
    ph = log[:, cols.index("phase")]
    return cols, log[(ph == PHASE_CODE["step"]) | (ph == PHASE_CODE["hold"])]


@pytest.mark.process
@pytest.mark.slow
def test_heading_does_not_swing_through_the_reference_in_a_climb_at_full_thrust(tmp_path):
    af = _heavy_airframe(tmp_path / "heavy.toml")
    o, out = _fly(tmp_path, "10,-10,-10@90", af)
    cols, fl = _log(out)
    t = fl[:, cols.index("t")] - fl[0, cols.index("t")]
    turn = fl[t < 4.0]                                       # the turn, at full thrust most of it
    d = np.unwrap(turn[:, cols.index("psi")]) - turn[:, cols.index("psi_ref")]
    s = np.sign(d[np.abs(d) > math.radians(1.0)])
    crossings = int(np.sum(s[1:] != s[:-1]))
    assert crossings <= CROSSINGS_MAX, f"the heading crossed the reference {crossings} times (> 1 deg)"
    lag = float(np.max(np.abs(turn[:, cols.index("r")] - turn[:, cols.index("r_cmd")])))
    assert lag <= RATE_MISS_MAX_RAD_S, f"yaw rate off the one sent by up to {lag:.2f} rad/s"
    assert max(o.metrics[a]["overshoot_pct"] for a in "xyz") <= 5.0, o.metrics
    hold = fl[fl[:, cols.index("phase")] == PHASE_CODE["hold"]]
    assert abs(math.degrees(np.unwrap(hold[:, cols.index("psi")])[-1]) + 90.0) < 1.0


@pytest.mark.process
@pytest.mark.slow
def test_heavy_ardupilot_rates_turn_costs_no_settling_and_the_heading_settles(tmp_path):
    af = _heavy_airframe(tmp_path / "heavy.toml")
    turn, out = _fly(tmp_path, "2,0,-2@90", af)
    straight, straight_out = _fly(tmp_path, "2,0,-2", af)
    cols, fl = _log(out)
    cs, fs = _log(straight_out)
    t = fl[:, cols.index("t")] - fl[0, cols.index("t")]
    ts = fs[:, cs.index("t")] - fs[0, cs.index("t")]
    for a in "xz":                                           # the axes that move (NED 2 m north, 2 m up)
        tt, tts = turn.metrics[a]["settling_time_s"], straight.metrics[a]["settling_time_s"]
        assert tt is not None and tts is not None, (a, tt, tts)
        assert turn.metrics[a]["overshoot_pct"] <= 5.0, (a, turn.metrics[a])
        # the turn costs the step nothing: its path stays on the straight step's (continuous, unlike the settling
        # time, which jumps by ~0.9 s when an overshoot of 1.8-2.1 % crosses the 2 % band)
        dev = float(np.max(np.abs(fl[:, cols.index(a)] - np.interp(t, ts, fs[:, cs.index(a)]))))
        assert dev <= PATH_DEV_MAX_M, f"{a}: {dev * 1000:.0f} mm off the straight step's path"
    cross = float(np.max(np.abs(fl[:, cols.index("y")])))   # the turn must not push the vehicle sideways
    assert cross <= CROSS_TRACK_MAX_M, f"{cross * 1000:.0f} mm off the line during the turn"
    psi = np.unwrap(fl[:, cols.index("psi")])
    target = -math.pi / 2                                    # NED yaw 90 deg = paper -90 deg
    assert abs(fl[-1, cols.index("psi_ref")] - target) < 1e-6
    over = math.degrees(max(0.0, float(np.max(target - psi))))      # past the target (turning toward -90 deg)
    assert over <= HEADING_OVERSHOOT_MAX_DEG, f"heading overshoot {over:.1f} deg"
    hold = fl[fl[:, cols.index("phase")] == PHASE_CODE["hold"]]
    t = hold[:, cols.index("t")]
    last = hold[t >= t[-1] - 1.0]                            # no cycle left in the hold's last second
    err = np.degrees(np.abs(np.unwrap(last[:, cols.index("psi")]) - target))
    assert err.max() < 1.0, f"heading off by up to {err.max():.2f} deg in the hold's last second"


# --- the estimate of ArduPilot's integrated heading target (yaw.HeadingTarget) --------------------------------------

class _Ctl:
    def __init__(self, shaper):
        self.filt_psi = shaper


@pytest.mark.unit
def test_target_integrates_the_sent_rate_slewed_at_the_autopilots_limit():
    tg = HeadingTarget(accel_max_rad_s2=2.0, tc_s=0.0)
    tg.reset(0.0)
    tg.advance(0.0, 0.0)
    tg.sent = 1.0                                            # a rate step: the target's rate ramps at 2 rad/s^2
    t = 0.0
    for _ in range(250):                                     # 1 s at 250 Hz, the vehicle not turning
        t += 0.004
        tg.advance(t, tg.psi)                                # measured = target: the clamp stays out of it
    # 0.5 s ramp (0.25 rad) + 0.5 s at 1 rad/s (0.5 rad)
    assert tg.rate == pytest.approx(1.0) and tg.psi == pytest.approx(0.75, abs=1e-6)
    jump = HeadingTarget(accel_max_rad_s2=0.0, tc_s=0.0)     # ATC_RATE_FF_ENAB 0: the rate is taken at once
    jump.reset(0.0)
    jump.advance(0.0, 0.0)
    jump.sent = 1.0
    jump.advance(0.5, 0.5)
    assert jump.psi == pytest.approx(0.5)


@pytest.mark.unit
def test_target_is_pulled_to_the_measured_heading_and_clamped_to_the_autopilots_error_bound():
    tg = HeadingTarget(tc_s=1.0, err_max_rad=math.radians(45.0))
    tg.reset(0.0)
    t = 0.0
    tg.advance(t, 0.1)
    for _ in range(250):                                     # nothing sent, the vehicle sits 0.1 rad off for 1 s
        t += 0.004
        d = tg.advance(t, 0.1)
    assert d == pytest.approx(0.1 * math.exp(-1.0), rel=0.01)
    d = tg.advance(t + 0.004, 2.0)                           # the vehicle far off: never more than 45 deg from it
    assert d == pytest.approx(math.radians(45.0))
    tg.reset(math.radians(179.0))                            # across +-180 deg: the short way round
    assert tg.advance(0.0, math.radians(-179.0)) == pytest.approx(math.radians(2.0))


@pytest.mark.unit
def test_target_rejects_bad_limits():
    for kw in ({"accel_max_rad_s2": -1.0}, {"tc_s": math.nan}, {"err_max_rad": math.inf}):
        with pytest.raises(ValueError):
            HeadingTarget(**kw)


@pytest.mark.unit
def test_target_for_reads_arducopters_yaw_shaping():
    assert target_for({}).accel_max == pytest.approx(math.radians(270.0))           # ArduCopter defaults
    assert target_for({"ATC_ACCEL_Y_MAX": 9000.0}).accel_max == pytest.approx(math.radians(90.0))
    assert target_for({"ATC_RATE_FF_ENAB": 0.0, "ATC_ACCEL_Y_MAX": 9000.0}).accel_max == 0.0
    assert target_for({"ATC_ACCEL_Y_MAX": None}).accel_max == pytest.approx(math.radians(270.0))


@pytest.mark.unit
def test_sent_body_rates_turn_the_target_at_the_euler_heading_rate_and_held_heading_resets_it():
    ys = YawShaper(1.0, 1.0, 0.004)
    ys.reset(0.0)
    ys.target = HeadingTarget(tc_s=0.0)
    ctl = _Ctl(ys)
    assert target_offset(ctl, 0.0, 0.0) == 0.0
    phi, theta = math.radians(20.0), math.radians(-15.0)
    record_sent(ctl, (0.0, 0.3, 1.0), phi, theta)            # tilted: q sin(phi) + r cos(phi), over cos(theta)
    target_offset(ctl, 0.1, 0.0)
    rate = (0.3 * math.sin(phi) + math.cos(phi)) / math.cos(theta)
    assert ys.target.psi == pytest.approx(rate * 0.1)
    hold_heading(ctl, True, 0.2)                             # on the ground ArduPilot's yaw target is the heading
    assert ys.target.psi == pytest.approx(0.2) and target_offset(ctl, 0.2, 0.2) == 0.0
    assert target_offset(_Ctl(YawShaper(1.0, 1.0, 0.004)), 0.0, 1.0) == 0.0        # none installed: measured
