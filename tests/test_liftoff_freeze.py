"""A freeze of quadlink right after lift-off (issue 14: "a 0.6 s freeze at any moment of the step ends within 1 m of
the path"): the rates output's bound on the tilt a held rate carries beyond the tilt asked, while the climb's plan
accelerates (offboard/heldrates.py _excess_rate_bound).

At 86f341a a 0.6 s freeze 0.2 s into ArduPilot's rates (10, -10, -10) step held p/q -1.04/+1.04 rad/s from the ground
(the tilt-up of a lift-off): 59 deg and 4.6 m/s sideways at the resume, then the turn-back at the z loop's thrust
ceiling took it to 10 m/s sideways while z was below 1.2 m: 6.12 m off the path the unfrozen flight climbs (PX4 3.66 m;
PX4 rates (3, -2, -4) 1.62 m). The toward-target bound let it pass: it only asks the held rate to stop short of the
target + margin, 14 m away. The flights are lockstep (vehicle time: the load does not enter), over real UDP."""
from __future__ import annotations

import math

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard.freeze import FreezeGovernor
from testkit import flightmatrix as fm

G = 9.81
NO_PLOTS = ("--no-plots",)


def _gov():
    ctl = SMCController(load_airframe(), load_gains("robust_inner"), 250.0, output="rates")
    return FreezeGovernor(ctl, hold_s=0.6, margin_m=0.5, lag_xy_s=0.295, tilt_max_rad=math.radians(35.0))


def _excess_way_m(gov, p, q, st, b, dt=1e-4):
    """The bound's criterion integrated independently (fine Euler steps): the way and the speed that the tilt beyond
    tp = max(|attitude_ref|, |tilt|) adds, the tilt growing at (q, -p) for the hold at the held force, then turned
    back to level over the reaction lag at the recovery's (f_max); |e| + |u| L + |u|^2 / (2 b). tp: the filtered
    command's tilt, the plan's (its acceleration) or the vehicle's, the largest."""
    ctl = gov._ctl
    ar, pr = ctl.attitude_ref, ctl.position_ref
    t_plan = math.atan2(math.hypot(pr[2], pr[5]), G + pr[8])          # the tilt of the plan's acceleration
    tp = max(math.hypot(ar[0], ar[1]), t_plan, math.hypot(st[0], st[2]))
    f = (G + gov._az_sent) / (math.cos(st[0]) * math.cos(st[2]))
    f_rec = max(f, ctl.f_max)
    T, L = gov.T, gov.lag_xy_s
    e, u = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    t = 0.0
    while t < T + L - 1e-12:
        if t < T:
            tx, ty, ff = st[2] + q * t, -st[0] - p * t, f
        else:
            s = 1.0 - (t - T) / L
            tx, ty, ff = (st[2] + q * T) * s, (-st[0] - p * T) * s, f_rec
        tn = math.hypot(tx, ty)
        a = [0.0, 0.0, 0.0]
        if tn > tp:      # the thrust direction of the tilt minus that of the tilt clipped to tp (same azimuth)
            a = [ff * (math.sin(tn) - math.sin(tp)) * tx / tn, ff * (math.sin(tn) - math.sin(tp)) * ty / tn,
                 ff * (math.cos(tn) - math.cos(tp))]
        for i in range(3):
            e[i] += u[i] * dt
            u[i] += a[i] * dt
        t += dt
    un = math.sqrt(sum(x * x for x in u))
    return math.sqrt(sum(x * x for x in e)) + un * L + un * un / (2.0 * b)


def _lift_off_state():
    st = [0.0] * 12
    st[6] = 0.008                                   # 8 mm up, at rest, level (the moment of the 6.12 m miss)
    return st


def test_lift_off_tilt_up_rate_is_cut_to_what_stays_within_the_margin():
    gov = _gov()
    gov._ctl.attitude_ref = (-0.18, 0.18, 0.0)    # the position loop asks ~0.25 rad toward the target ...
    gov._ctl.position_ref = (0.0, 0.0, 3.0, 0.0, 0.0, 3.0, 0.0, 0.0, 3.0)    # ... its plan 0.32 rad, the larger
    gov._az_sent = 0.36 * G                          # the lift-off thrust held: 1.36 g
    st, b = _lift_off_state(), 2.08
    p, q = gov.rate_bound_xy(-1.04, 1.04, st, (10.0, 10.0, 10.0), b)
    assert 0.0 < q < 1.04 and p == pytest.approx(-q, rel=1e-9)      # cut, its direction kept
    assert gov.n_excess_limited == 1
    way = _excess_way_m(gov, p, q, st, b)
    assert way == pytest.approx(gov.margin_m, rel=0.05)              # the largest rate whose excess way is the margin
    # held uncut, the same criterion is far outside the margin (the miss it was)
    assert _excess_way_m(gov, -1.04, 1.04, st, b) > 4.0 * gov.margin_m


def test_the_recovery_thrust_ceiling_counts():
    """The turn-back after the resume is flown at the thrust the restarted climb asks (its U1 ceiling in every lift-off
    miss): a vehicle with a higher ceiling gets a smaller held rate."""
    qs = []
    for f_max in (15.0, 20.0, 30.0):
        gov = _gov()
        gov._ctl.f_max = f_max
        gov._ctl.attitude_ref = (0.0, 0.25, 0.0)
        gov._ctl.position_ref = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0)      # the climb's plan accelerates
        gov._az_sent = 0.36 * G
        qs.append(gov.rate_bound_xy(0.0, 1.2, _lift_off_state(), (10.0, 0.0, 10.0), 2.08)[1])
    assert qs[0] > qs[1] > qs[2] > 0.0


def test_rates_within_the_asked_tilt_or_turning_back_pass_unchanged():
    gov = _gov()
    gov._az_sent = 0.36 * G
    gov._ctl.attitude_ref = (0.0, 0.5, 0.0)
    gov._ctl.position_ref = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0)
    st = _lift_off_state()
    assert gov._excess_rate_bound(0.0, 0.3, st, 2.08) == (0.0, 0.3)          # reaches 0.2 of the asked 0.5 rad
    st2 = list(st)
    st2[2] = 0.6                                     # tilted 0.6 rad toward +x, more than asked: turning back is free
    assert gov._excess_rate_bound(0.0, -1.5, st2, 2.08) == (0.0, -1.5)
    assert gov.n_excess_limited == 0
    assert gov._excess_rate_bound(0.0, 1.5, st, 2.08)[1] < 1.5                 # while the climb's plan accelerates ...
    gov.lift_force_held = False                      # through RotorPy's torque-law inversion: a held torque, not
    assert gov._excess_rate_bound(0.0, 1.5, st, 2.08) == (0.0, 1.5)          # a held rate (its rates turn, 2 x offline)
    gov.lift_force_held = True
    gov._ctl.position_ref = (0.0,) * 9
    assert gov._excess_rate_bound(0.0, 1.5, st, 2.08) == (0.0, 1.5)          # ... only (the nominal tilt changes)


@pytest.mark.parametrize("autopilot,step", [("ardupilot", "10,-10,-10"), ("px4", "3,-2,-4")])
def test_freeze_right_after_lift_off_ends_on_the_path(tmp_path, autopilot, step):
    """0.6 s frozen at 0.05 x the offline settling after the step starts (0.20 s / 0.13 s: 8 mm up / still on the
    ground), in vehicle time; within 1 m of the path the same case flies without it (86f341a: 6.12 m / 1.62 m)."""
    o = fm.judge(fm.run_case(fm.Case(autopilot, "rates", step, "vfreeze:0.6@0.05", fly_args=NO_PLOTS),
                             tmp_path / "flight"))
    assert o.ok, f"{o.case.name}: {o.failures}\n{o.log_tail}"
    link = o.metrics["link"]
    assert link["stalls"] == 1 and 0.59 < link["max_stall_s"] < 0.62
    assert link["freeze_excess_limited_ticks"] > 0
