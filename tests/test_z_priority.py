"""The z lag priority of the observer laws (Gains.z_lag_priority_1_s, docs/control.md 11.3) and the z bound.

* The bang-bang z bound is the closed form of a rest-to-rest climb with z'' in [-g, T_max/m - g]: checked
  against an independent integration of that bang-bang trajectory (gravity asymmetry: a climb accelerates at
  T/W - 1 g and brakes at g, a descent the reverse).
* The x/y tilt budget with the priority never exceeds the budget without it, and never drops below the braking
  acceleration the x/y reference's braking curve counted on (its no-overshoot plan).
* The x/y braking plan while z brakes (Gains.xy_brake_after_z_fraction): the equivalent constant deceleration of
  a stop that brakes at a1 until the vertical reference stops and at a2 afterwards, against an integration.
* Closed loop: a heavy, weak-rotored vehicle (T/W 1.45) behind its climb -- the priority lets the z feedback
  take the thrust it needs, so the vehicle lags its vertical reference less and settles in z sooner, without
  x/y overshoot.
"""
from pathlib import Path
import math

import numpy as np
import pytest

from quadlink.analysis import bangbang
from quadlink.control.controller import SMCController
from quadlink.control.reference import two_stage_braking
from quadlink.core.ops import ARRAY
from quadlink.core.params import load_airframe, load_gains
from quadlink.sim.batch import Stacked, simulate_batch
from quadlink.sim.closedloop import LOG_COLUMNS

AF = load_airframe()
# S6, robust.toml until session 9 (bench/gains_front/S6.toml, verbatim): the base these tests were built on
ROBUST = load_gains(Path(__file__).resolve().parents[1] / "bench" / "gains_front" / "S6.toml")
G = AF.gravity_m_s2


def _bang_bang_climb(d, a_up, a_dn, dt=1e-4):
    """Integrate z'' = +a_up until the braking distance v^2/(2 a_dn) reaches the rest of d, then -a_dn."""
    z = v = t = 0.0
    t_pass = None
    while v >= 0.0:
        a = -a_dn if v * v / (2.0 * a_dn) >= d * 1.02 - z else a_up   # come to rest at the band's far edge
        z, v, t = z + v * dt + 0.5 * a * dt * dt, v + a * dt, t + dt
        if t_pass is None and z >= 0.98 * d:
            t_pass = t
    return t_pass


@pytest.mark.parametrize("tw", [2.01, 1.45, 1.3])
def test_z_bound_is_the_asymmetric_bang_bang_climb(tw):
    """The z settling bound for a 10 m climb: accelerate at (T/W - 1) g, brake at g (rotors off), the time it
    passes 9.8 m on the way to rest at 10.2 m. A descent swaps the two accelerations (NED (0, 0, -10) is a climb)."""
    af = AF.__class__(**{**AF.__dict__, "mass_kg": AF.thrust_max_N / (tw * G)})
    b = bangbang.bounds(af, 35.0, (0.0, 0.0, 10.0))["z"]
    assert b["accel_m_s2"] == pytest.approx((tw - 1.0) * G, rel=1e-9)
    assert b["brake_m_s2"] == pytest.approx(G, rel=1e-9)
    assert b["settling_time_s"] == pytest.approx(_bang_bang_climb(10.0, (tw - 1.0) * G, G), abs=1e-3)
    down = bangbang.bounds(af, 35.0, (0.0, 0.0, -10.0))["z"]
    assert down["settling_time_s"] == pytest.approx(_bang_bang_climb(10.0, G, (tw - 1.0) * G), abs=1e-3)


def _budgets(k_lag, s8, state, target=(10.0, 10.0, 10.0), ticks=5):
    """(a_lim, a_brake) the x/y shaper got on the last of `ticks` ticks, with the last tick's s8 forced."""
    ctl = SMCController(AF, ROBUST.replace(z_lag_priority_1_s=k_lag), 250.0)
    ctl.start(state, target, 0.0)
    seen = {}
    step = ctl.shape_xy.step

    def spy(tx, ty, a_lim=None, a_brake=None):
        seen["a_lim"], seen["a_brake"] = a_lim, a_brake
        return step(tx, ty, a_lim, a_brake)
    ctl.shape_xy.step = spy
    for _ in range(ticks):
        ctl.s = ctl.s[:3] + (s8,) + ctl.s[4:]
        ctl.update_position(state)
    _budgets.last = ctl
    return seen["a_lim"], seen["a_brake"]


@pytest.mark.parametrize("s8", [-2.0, -0.1, 0.0, 0.5, 2.0])
def test_priority_budget_is_below_the_plain_budget_and_above_the_braking_plan(s8):
    """With the priority the x/y reference gets at most what it gets without it (the z catch-up comes first) and
    at least the braking acceleration its braking curve counts on (min(a_brake, plain budget)); a vehicle behind
    its climb (s8 < 0) gets strictly less: at s8 = -0.1 m/s, k = 3/s the catch-up needs 0.3 m/s^2 more vertical
    specific force, which near the top of the thrust circle costs sqrt-law more tilt (between the two bounds);
    at -2 m/s it needs more than the rotors have and the budget is the braking plan's."""
    state = [0.0] * 12
    state[6], state[7] = 3.0, 2.0            # climbing, below the reference
    plain, brake = _budgets(0.0, s8, state)
    prio, brake2 = _budgets(3.0, s8, state)
    assert brake2 == pytest.approx(brake)
    assert prio <= plain + 1e-12
    assert prio >= min(brake, plain) - 1e-12
    if s8 < 0:
        assert prio < plain - 0.1
    if s8 == -0.1:
        ctl = _budgets.last
        f_top = ctl.obs_tr.kappa * ctl.f_max                 # the estimated thrust circle [m/s^2]
        fz = G + ctl.shape_z.a + 0.3                          # the vertical reference's + the catch-up
        reserve = ROBUST.reserve_disturbance_fraction * math.hypot(ctl.obs_tr.dx, ctl.obs_tr.dy)
        assert ROBUST.envelope_fraction == 1.0
        assert brake + 0.1 < prio
        assert prio == pytest.approx(math.sqrt(f_top ** 2 - fz ** 2) - reserve, rel=1e-9)
    if s8 == -2.0:
        assert prio == pytest.approx(brake)


@pytest.mark.slow          # ~3 s of CPU: `make check` skips it, `make test` runs it
def test_priority_lets_a_weak_vehicle_catch_up_its_climb_without_xy_overshoot():
    """A vehicle 30 % heavier with rotors 5 % short of the model's w_max (T/W 1.40 believed 2.01) and 15 ms motor
    lag climbs [10, 10, 10] on robust.toml with and without its priority: with it the largest lag behind the
    vertical reference is smaller, z settles sooner, and x/y overshoots less, not more (the x/y reference keeps
    its braking plan; without the priority the x/y feedback is starved while z catches up, then overshoots)."""
    plant = Stacked.broadcast(AF, 2, mass_kg=AF.mass_kg * 1.3, omega_max_rad_s=AF.omega_max_rad_s * 0.95,
                              motor_tau_s=0.015)
    assert plant.row(0).thrust_to_weight == pytest.approx(1.40, abs=0.01)
    assert ROBUST.z_lag_priority_1_s > 0
    gains = Stacked.of([ROBUST.replace(z_lag_priority_1_s=0.0), ROBUST])
    res = simulate_batch(plant, gains, (10.0, 10.0, 10.0), 8.0, model=AF, hold_s=1.0, record=True)
    cols = {c: i for i, c in enumerate(LOG_COLUMNS)}
    lag = (res.log[:, cols["zr"], :] - res.log[:, cols["z"], :]).max(axis=0)
    assert res.converged.all()
    assert lag[1] < 0.8 * lag[0]
    assert res.settling_s["z"][1] < res.settling_s["z"][0] - 0.1
    for a in "xy":
        assert res.overshoot_pct[a][1] < 3.0          # measured 2.0 % (10 % without the priority)
        assert res.overshoot_pct[a][1] <= res.overshoot_pct[a][0]
    assert math.isfinite(res.settling_s["x"][1])


def test_priority_off_is_bit_identical():
    """z_lag_priority_1_s = 0 (the default) changes nothing: the same floats as a controller built before it."""
    state = [0.0] * 12
    a = _budgets(0.0, -1.0, state)
    b = _budgets(0.0, 0.0, state)
    assert a == b
    assert np.isfinite(a[0])


def _stop_distance(v, t1, a1, a2, dt=1e-5):
    """Integrate a stop from v: decelerate at a1 until t1, then at a2."""
    x = t = 0.0
    while v > 0.0:
        a = a1 if t < t1 else a2
        step = min(dt, v / a)
        x, v, t = x + v * step - 0.5 * a * step * step, v - a * step, t + step
    return x


@pytest.mark.parametrize("v, t1, a1, a2", [(6.0, 0.8, 3.0, 6.5), (2.0, 1.0, 3.0, 6.5), (6.0, 0.0, 3.0, 6.5),
                                           (8.0, 2.5, 1.2, 6.9), (5.0, 0.4, 4.0, 4.0)])
def test_two_stage_braking_is_the_constant_deceleration_with_the_same_stopping_distance(v, t1, a1, a2):
    """v^2 / (2 a_eq) equals the stopping distance of 'a1 for t1, then a2' (integrated), a_eq lies in [a1, a2],
    is a1 when the stop ends before t1 and a2 when t1 = 0."""
    a_eq = two_stage_braking(v, t1, a1, a2)
    assert v * v / (2.0 * a_eq) == pytest.approx(_stop_distance(v, t1, a1, a2), rel=1e-4)
    assert a1 - 1e-12 <= a_eq <= a2 + 1e-12
    if v <= a1 * t1:
        assert a_eq == pytest.approx(a1)
    if t1 == 0.0:
        assert a_eq == pytest.approx(a2)
    arr = two_stage_braking(np.array([v, 0.0]), np.array([t1, t1]), np.array([a1, a1]), np.array([a2, a2]),
                            ARRAY)
    assert arr[0] == pytest.approx(a_eq, rel=1e-15)
    assert arr[1] == pytest.approx(a1)
