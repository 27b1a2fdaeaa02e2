"""The x/y feedback's braking share of the thrust vector (Gains.xy_feedback_share_m_s2 R; control/xyshare.py,
docs/control.md 11.15).

With an observer law the z law's vertical specific force is capped at fz_top so that the thrust circle of radius f_max
leaves a horizontal acceleration a_h: sqrt(f_max^2 - fz_top^2) = a_h exactly. With R > 0, a_h also counts the x/y
feedback's deceleration along the vehicle's velocity (up to R), never below the vertical plan's own g + a_z. Closed
forms of that cap (the identity, the catch-up that waits, the plan's floor, none while falling, per-vehicle R), the
issue-10 vehicle that drifted 12.8 % past its target (row 2 of the session-12 wider populations, seed 42 run 125:
0.825 kg, T/W 1.49, 39.5 ms motors), a heavy vehicle's descent and the nominal step unchanged; batch == scalar.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control import xyshare
from quadlink.core.ops import ARRAY, SCALAR
from quadlink.core.params import Gains, ParamError, load_airframe, load_gains
from quadlink.sim.batch import simulate_batch
from quadlink.studies.montecarlo import Scenario, sample

AF = load_airframe()
BASE = load_gains("robust").replace(xy_feedback_share_m_s2=0.0, climb_lag_aim_fraction=0.0,
                                    rotor_ceiling_floor_fraction=0.0)   # the share alone (robust.toml
# has the lagging climb's aim since session 16, which alone brings run 125 below to 5.3 %: test_climb_aim.py, and the
# learned rotor ceiling since session 17: both off here)
ON = BASE.replace(xy_feedback_share_m_s2=2.0)
G = AF.gravity_m_s2
F_MAX = 11.0                     # a weak vehicle's estimated full specific thrust [m/s^2] (T/W 1.12)


def _ctl(share, a_plan=0.0, ops=SCALAR):
    return SimpleNamespace(ops=ops, c=SimpleNamespace(gravity_m_s2=G), gains=SimpleNamespace(
        xy_feedback_share_m_s2=share), shape_z=SimpleNamespace(a=a_plan))


def test_off_by_default_and_bad_values():
    assert Gains.__dataclass_fields__["xy_feedback_share_m_s2"].default == 0.0
    for bad in (-1.0, float("nan")):
        with pytest.raises(ParamError, match="xy_feedback_share_m_s2"):
            BASE.replace(xy_feedback_share_m_s2=bad)


def test_the_cap_leaves_the_reference_the_estimate_and_the_feedbacks_braking_on_the_circle():
    axr, ayr, dxh, dyh = 0.3, -0.4, 0.6, 0.8           # |a_r| 0.5, |d_hat| 1.0
    v = (2.0, 0.0)                                       # moving +x at 2 m/s
    fb = (-1.2, 0.5)                                     # the feedback's part: brakes 1.2 m/s^2, 0.5 sideways
    ax, ay = axr + fb[0] - dxh, ayr + fb[1] - dyh        # the command after the estimate is cancelled
    off = xyshare.fz_top(_ctl(0.0), F_MAX, axr, ayr, dxh, dyh, ax, ay, *v, 0.0)
    assert math.sqrt(F_MAX ** 2 - off ** 2) == pytest.approx(1.5, abs=1e-12)         # |a_r| + |d_hat|
    on = xyshare.fz_top(_ctl(2.0), F_MAX, axr, ayr, dxh, dyh, ax, ay, *v, 0.0)
    assert math.sqrt(F_MAX ** 2 - on ** 2) == pytest.approx(1.5 + 1.2, abs=1e-12)   # + the braking part
    capped = xyshare.fz_top(_ctl(0.7), F_MAX, axr, ayr, dxh, dyh, ax, ay, *v, 0.0)
    assert math.sqrt(F_MAX ** 2 - capped ** 2) == pytest.approx(1.5 + 0.7, abs=1e-12)  # ... up to R
    # what it costs z is second order on the circle: (a2^2 - a_h^2) / (2 f_max) to 3 % at f_max 11
    assert off - capped == pytest.approx((2.2 ** 2 - 1.5 ** 2) / (2 * F_MAX), rel=0.03)


def test_a_feedback_that_pulls_along_the_velocity_waits_as_before():
    """Catching up with a plan ahead (the feedback along v) gets no share: only a stop takes z's thrust."""
    for fb in ((1.5, 0.0), (0.0, 1.5), (0.0, 0.0)):
        off = xyshare.fz_top(_ctl(0.0), F_MAX, 0.0, 0.0, 0.0, 0.0, fb[0], fb[1], 2.0, 0.0, 0.0)
        on = xyshare.fz_top(_ctl(2.0), F_MAX, 0.0, 0.0, 0.0, 0.0, fb[0], fb[1], 2.0, 0.0, 0.0)
        assert on == off == F_MAX


def test_never_below_the_vertical_plans_own_thrust_nor_above_the_old_cap():
    args = (F_MAX, 0.0, 0.0, 0.5, 0.0, -3.0 - 0.5, 0.0, 1.0, 0.0, 0.2)   # brakes 3 m/s^2 at 1 m/s, wind 0.5
    top_r = math.sqrt(F_MAX ** 2 - (0.5 + 2.0) ** 2)
    old = math.sqrt(F_MAX ** 2 - 0.5 ** 2)
    assert xyshare.fz_top(_ctl(2.0, a_plan=0.0), *args) == pytest.approx(top_r, abs=1e-12)   # g < top_r
    plan = top_r - G + 0.1                                          # the plan climbs at a z above top_r
    assert xyshare.fz_top(_ctl(2.0, a_plan=plan), *args) == pytest.approx(G + plan, abs=1e-12)
    assert xyshare.fz_top(_ctl(2.0, a_plan=5.0), *args) == pytest.approx(old, abs=1e-12)     # capped at the old


def test_nothing_is_taken_while_the_vehicle_falls():
    """Falling (v_z < 0) the z law's extra thrust brakes the descent: the cap is the old one; at v_z = 0 the share acts."""
    args = (F_MAX, 0.0, 0.0, 0.0, 0.0, -3.0, 0.0, 1.0, 0.0)            # the feedback brakes 3 m/s^2 at 1 m/s
    assert xyshare.fz_top(_ctl(2.0), *args, -0.01) == F_MAX
    assert xyshare.fz_top(_ctl(2.0), *args, 0.0) == pytest.approx(math.sqrt(F_MAX ** 2 - 4.0), abs=1e-12)


def test_per_vehicle_shares_in_arrays():
    """(N,) arrays: each vehicle its own R (0 = the old cap), the same values as the float calls."""
    r = np.array([0.0, 0.7, 2.0, 2.0])
    ax, vx = np.array([-3.0, -3.0, -3.0, 1.0]), np.array([1.0, 1.0, 1.0, 1.0])
    z = np.zeros(4)
    got = xyshare.fz_top(_ctl(r, a_plan=z, ops=ARRAY), F_MAX + z, z, z, z, z, ax, z, vx, z, z)
    want = [xyshare.fz_top(_ctl(float(r[k])), F_MAX, 0.0, 0.0, 0.0, 0.0, float(ax[k]), 0.0, 1.0, 0.0, 0.0)
            for k in range(4)]
    assert got == pytest.approx(want, abs=1e-12)
    assert got[0] == got[3] == F_MAX


def _fly_125(gains):
    """Run 125 of `quadlink montecarlo --vary mass=0.3,inertia=0.3,motor_tau=0.04,omega_max=0.1 --wind 3,1 --seed 42`
    (run i depends only on (seed, i)); returns the BatchResult."""
    sc = Scenario(airframe=AF, gains=BASE, vary=(("mass", 0.3), ("inertia", 0.3), ("motor_tau", 0.04),
                                                 ("omega_max", 0.1)), wind_mean_m_s=3.0, wind_gust_m_s=1.0, seed=42)
    plant, wind, params = sample(sc, 125, 126)
    assert params["mass_kg"][0] == pytest.approx(0.825, abs=1e-3)            # the vehicle this test is about
    assert params["motor_tau_s"][0] == pytest.approx(0.0395, abs=1e-3)
    return simulate_batch(plant, gains, (10.0, 10.0, 10.0), 10.0, model=sc.airframe, wind=wind, hold_s=1.0)


def test_the_slow_motor_vehicle_no_longer_drifts_past_its_target():
    """Off: after z's climb brake the z law asks the whole circle (U1 held low by the attitude ceiling), the tilt is the
    wind's and x drifts 12.8 % past; on: the feedback brakes it (< 5 %; it falls at times, rule 3) and it settles
    sooner."""
    off, on = _fly_125(BASE), _fly_125(ON)
    assert off.overshoot_pct["x"][0] > 10.0
    assert max(on.overshoot_pct["x"][0], on.overshoot_pct["y"][0]) < 5.0        # 3.2 %: the max
    assert on.settling_s["x"][0] < off.settling_s["x"][0] - 2.0
    assert on.settling_s["z"][0] < off.settling_s["z"][0]
    assert bool(on.converged[0])


def test_a_heavy_vehicles_descent_keeps_its_z_braking():
    """Run 449 of the listed population at seed 777 (0.823 kg, T/W 1.30) on (-5, 5, -3): z passes its target by 2.1 %
    with the field off; taking the z law's thrust while it brakes the fall gave 5.9 %; with rule (3) no more than off."""
    sc = Scenario(airframe=AF, gains=BASE, vary=(("mass", 0.3), ("inertia", 0.3), ("motor_tau", 0.02),
                                                 ("omega_max", 0.1)), wind_mean_m_s=3.0, wind_gust_m_s=1.0, seed=777)
    plant, wind, params = sample(sc, 449, 450)
    assert params["mass_kg"][0] == pytest.approx(0.823, abs=1e-3)
    off, on = (simulate_batch(plant, g, (-5.0, 5.0, -3.0), 6.0, model=AF, wind=wind) for g in (BASE, ON))
    assert off.overshoot_pct["z"][0] > 1.5
    assert on.overshoot_pct["z"][0] <= off.overshoot_pct["z"][0] + 0.1
    assert on.settling_s["z"][0] <= off.settling_s["z"][0] + 0.05


def test_the_nominal_step_is_unchanged():
    """The nominal vehicle follows its plans: its x/y and z settle as with the field off (to 2 ms), no overshoot more."""
    off, on = (simulate_batch(AF, g, (10.0, 10.0, 10.0), 6.0, model=AF) for g in (BASE, ON))
    for ax in "xyz":
        assert on.settling_s[ax][0] == pytest.approx(off.settling_s[ax][0], abs=0.002)
        assert on.overshoot_pct[ax][0] <= off.overshoot_pct[ax][0] + 0.02


def test_batch_equals_scalar_with_per_vehicle_shares():
    weak = AF.__class__(**{**AF.__dict__, "mass_kg": 0.84, "motor_tau_s": 0.035, "omega_max_rad_s":
                           AF.omega_max_rad_s * 0.92})
    assert_batch_equals_scalar([weak, AF, weak], [ON, ON, BASE.replace(xy_feedback_share_m_s2=0.7)],
                               (10.0, 10.0, 10.0), 4.0)
