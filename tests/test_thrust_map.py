"""The setpoint -> force curve quadlink sends the collective thrust through (quadlink/offboard/thrustmap.py): the
autopilot's output stage (PX4 THR_MDL_FAC; ArduPilot MOT_THST_EXPO, MOT_SPIN_MIN/MAX) and the motors fitted to the
reported hover point. Before, a straight line through the hover point: on the bundled ArduPilot (MOT_THST_EXPO 0.65,
SPIN 0.15..0.95, motors of SIM_MOT_FAC 0.5) it said 0 N at setpoint 0 and 15.0 N at 1 where the vehicle gives
1.1 N and 11.9 N, so the climbs got 0.85 of the thrust asked for and a braked climb got 1.1 N instead of none; and
quadlink's attitude-priority ceiling, fed by the autopilot's lag, capped U1 in the climbs (ArduPilot attitude
(-6, 4, -3): z 2.21 x offline; docs/history/flying-real-vehicles-sessions.md 11.6)."""
from __future__ import annotations

import pytest

from quadlink.core.params import load_airframe
from quadlink.offboard import thrustmap as tmap
from sim_vehicle.inner import make_controller
from sim_vehicle.inner.motors import hover_throttle, quadratic_thrust
from sim_vehicle.inner.params import AIRFRAME_VALUES, AP_ROWS, PLANT_ROWS, PX4_ROWS
from testkit import flightmatrix as fm

AF = load_airframe()


def _vehicle(autopilot):
    """(setpoint -> force [N] of the bundled vehicle's own output chain and plant motors, its reported hover)."""
    vals = {r[0]: r[3] for r in PX4_ROWS + AP_ROWS + PLANT_ROWS}     # (key, name, integer?, default, ...)
    vals.update(AIRFRAME_VALUES["OS4"])
    ctl = make_controller(autopilot, 0.002)
    ctl.configure(vals.__getitem__)
    fac = vals["sim_mot_fac"]
    hover = hover_throttle(ctl.output_chain, fac, AF.hover_throttle)
    return (lambda u: AF.thrust_max_N * quadratic_thrust(ctl.output_chain(u), fac)), hover, vals


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_the_modelled_curve_is_the_vehicles_own(autopilot):
    """From the parameters the vehicle reports (and the hover point), quadlink's model of the output stage + motors
    reproduces the bundled vehicle's independent implementation (sim_vehicle/inner: AP_MotorsMulticopter's
    thrust_to_actuator, PX4's THR_MDL_FAC inversion, the plant's motor curve) across the whole range."""
    true, hover, v = _vehicle(autopilot)
    reported = {"THR_MDL_FAC": v["thr_mdl_fac"], "MOT_THST_EXPO": v["mot_thst_expo"],
                "MOT_SPIN_MIN": v["mot_spin_min"], "MOT_SPIN_MAX": v["mot_spin_max"]}
    chain = tmap.chain_from_params(autopilot, reported)
    force, k = tmap.force_curve(chain, hover, AF.weight_N, AF.thrust_max_N)
    assert k == pytest.approx(v["sim_mot_fac"], abs=1e-6)
    m = tmap.ThrustMap(hover, AF.weight_N, force=force)
    for u in (0.0, 0.1, 0.3, hover, 0.6, 0.8, 0.95, 1.0):
        assert m.force(u) == pytest.approx(true(u), rel=2e-3, abs=2e-3)
        assert m.setpoint(m.force(u)) == pytest.approx(u, abs=1e-9)
    line = tmap.ThrustMap(hover, AF.weight_N)                 # the old map: the line through the hover point
    if autopilot == "ardupilot":                             # 1.1 N at 0 and 11.9 N at 1, the line 0 and 15.0 N
        assert m.force_min_N == pytest.approx(1.105, abs=0.01) and line.force_min_N == 0.0
        assert m.force(1.0) == pytest.approx(11.87, abs=0.02) and line.force(1.0) > 14.9
    else:                                                    # THR_MDL_FAC matches the motors: the same line
        for u in (0.2, 0.5, 0.9):
            assert m.force(u) == pytest.approx(line.force(u), rel=1e-3)


def test_fit_clipped_still_holds_the_weight_at_hover():
    """A hover point no motor curve in k = 0..1 explains (an ESC command linear in thrust already below the hover
    fraction): k is clipped and the curve scaled so that the reported hover still holds the weight."""
    chain = tmap.OutputChain("px4", thr_mdl_fac=0.0)
    force, k = tmap.force_curve(chain, 0.3, AF.weight_N, AF.thrust_max_N)     # 0.3 < W / T_max = 0.497
    assert k == 0.0
    m = tmap.ThrustMap(0.3, AF.weight_N, force=force)
    assert m.force(0.3) == pytest.approx(AF.weight_N)
    assert m.hover_u == pytest.approx(0.3, abs=1e-9)
    with pytest.raises(ValueError, match="MOT_SPIN"):
        tmap.OutputChain("ardupilot", spin_min=0.5, spin_max=0.4)
    with pytest.raises(ValueError, match="increasing"):
        tmap.ThrustMap(0.5, AF.weight_N, force=lambda u: 1.0)


def test_ardupilot_climb_is_not_capped(tmp_path):
    """Lockstep (vehicle time): ArduPilot attitude (-6, 4, -3); its z settled 2.21 x offline with the line map and
    the attitude-priority ceiling on (z sagged 0.23 m while U1 was capped and then cut to 0); 1.38 x now. Judged on
    z (x/y: docs/history/flying-real-vehicles-sessions.md 11.6)."""
    case = fm.Case("ardupilot", "attitude", "-6,4,-3", fly_args=("--no-plots",))
    o = fm.judge(fm.run_case(case, tmp_path / "flight"))
    assert o.rc == 0, o.log_tail
    z, off = o.metrics["z"], o.offline["z"]
    assert z["overshoot_pct"] <= 5.0
    assert z["settling_time_s"] <= 1.6 * off["settling_time_s"], (z, off)
    link = o.metrics["link"]
    assert link["thrust_force_range_N"][0] > 0.5 and link["thrust_motor_factor"] == pytest.approx(0.5, abs=0.01)
