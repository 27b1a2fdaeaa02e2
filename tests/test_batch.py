"""Batch engine: the same equations as the scalar loop, over N vehicles, with per-vehicle parameters."""
import dataclasses
import math

import numpy as np
import pytest

from quadlink.sim.batch import Stacked, Wind, simulate_batch
from quadlink.core.params import ParamError, load_airframe, load_gains
from quadlink.sim.closedloop import LOG_COLUMNS

AF = load_airframe()
G = load_gains()


def _af(**kw):
    return dataclasses.replace(AF, **kw)


# Batch vs scalar tolerance, relative to each column's size. The two loops run the same equations through
# different floating-point paths (numpy's vectorised sin/cos/sqrt vs the math module), which differ in the last
# bit. The closed loop itself amplifies such differences: the *scalar* loop, run twice with one input moved by
# 1 ulp (yaw 0.3 -> nextafter, target z 8.0 -> nextafter), differs by up to 9e-9 (sign) and 1.3e-8 (sat) in
# some column over these 5 s (the switching function and the tilt/thrust saturations pick the other side of a
# boundary for one control period). So no bound below ~1e-8 can hold across numpy builds and CPUs (8.4e-9 was
# seen with `sign` on one of them). 1e-6 (10 um on a 10 m step) sits two orders above that and
# six below any real defect (a wrong term moves columns by > 1e-3). Identical floating-point paths are held to
# bit equality below (test_identical_vehicles_in_any_batch_are_bit_identical).
from batchcheck import BATCH_VS_SCALAR_REL, assert_batch_equals_scalar  # noqa: E402,F401 (the tolerance, re-exported)


@pytest.mark.parametrize("function", ["sign", "sat"])
def test_batch_equals_scalar_loop_per_vehicle(function):
    """Four different vehicles with four different gain sets in one batch reproduce, column by column,
    the scalar quadlink.sim.closedloop.simulate log of each vehicle to BATCH_VS_SCALAR_REL (relative to the
    column's size; see above for why not tighter)."""
    afs = [AF, _af(mass_kg=0.8), _af(ixx_kg_m2=9e-3, izz_kg_m2=1.5e-2, motor_tau_s=0.02),
           _af(omega_max_rad_s=300.0, rotor_inertia_kg_m2=8e-5)]
    gs = [G, G.replace(alpha_z_1_s=4.0, k_linear_z_1_s=3.0), G.replace(k_linear_xy_1_s=3.0),
          G.replace(alpha_roll_1_s=5.0, alpha_pitch_1_s=4.0, speed_max_xy_m_s=4.0)]
    gs = [g.replace(function=function) for g in gs]
    target = (10.0, -5.0, 8.0)
    res = assert_batch_equals_scalar(afs, gs, target, 5.0)
    for i in range(len(afs)):
        # the vehicles really are different (a batch of copies would pass trivially)
        if i:
            assert np.abs(res.log[:, 1:13, i] - res.log[:, 1:13, 0]).max() > 1e-3


@pytest.mark.parametrize("function", ["sign", "sat"])
def test_identical_vehicles_in_any_batch_are_bit_identical(function):
    """On identical floating-point paths the result is identical to the last bit, chattering or not: a vehicle
    alone (N = 1), three copies of it, and the same vehicle inside a batch of different vehicles give the same
    log bit for bit (nothing leaks between vehicles, and the batch position does not change the arithmetic)."""
    odd = _af(ixx_kg_m2=9e-3, izz_kg_m2=1.5e-2, motor_tau_s=0.02)     # the vehicle that chatters most with sign
    g = G.replace(function=function, k_linear_xy_1_s=3.0)
    kw = dict(duration_s=1.5, yaw_rad=0.3, record=True)     # the sign path differs from row ~20 on
    alone = simulate_batch(Stacked.of([odd]), Stacked.of([g]), (10.0, -5.0, 8.0), **kw).log[:, :, 0]
    copies = simulate_batch(Stacked.of([odd] * 3), Stacked.of([g] * 3), (10.0, -5.0, 8.0), **kw).log
    mixed = simulate_batch(Stacked.of([AF, odd, _af(mass_kg=0.8)]), Stacked.of([G.replace(function=function), g, g]),
                           (10.0, -5.0, 8.0), **kw).log
    for k in range(3):
        assert np.array_equal(copies[:, :, k], alone), f"copy {k} differs from the vehicle alone"
    assert np.array_equal(mixed[:, :, 1], alone)
    assert not np.array_equal(mixed[:, :, 0], alone)           # the other vehicles really are different


def test_stacked_is_a_struct_of_arrays_with_the_dataclass_names():
    st = Stacked.of([G, G.replace(alpha_z_1_s=5.125), G])
    assert isinstance(st.alpha_z_1_s, np.ndarray)
    assert st.alpha_z_1_s.tolist() == [G.alpha_z_1_s, 5.125, G.alpha_z_1_s]
    assert isinstance(st.alpha_roll_1_s, float)          # identical in every vehicle: stored once
    assert st.function == G.function
    assert st.row(1) == G.replace(alpha_z_1_s=5.125)
    assert st.take([2, 1]).row(1).alpha_z_1_s == 5.125
    with pytest.raises(ValueError, match="function"):
        simulate_batch(AF, Stacked.of([G, G.replace(function="sat" if G.function != "sat" else "sign")]),
                       duration_s=0.1)


def test_broadcast_validates_each_column_by_field_name():
    with pytest.raises(ParamError, match="mass_kg"):
        Stacked.broadcast(AF, 3, mass_kg=[0.65, -1.0, 0.7])
    with pytest.raises(ParamError, match="omega_max_rad_s"):   # below hover speed for that mass
        Stacked.broadcast(AF, 2, omega_max_rad_s=[320.0, 100.0])
    with pytest.raises(ValueError, match="no field"):
        Stacked.broadcast(AF, 2, weight=[1.0, 2.0])


# one batch serves the physics tests below: the controller believes the nominal airframe; the plants differ
MASS_RATIO = np.array([1.0, 0.7, 0.8, 1.2, 1.3, 1.0, 1.0, 1.0, 1.0, 1.0])
DRAG = np.array([0.0, 0, 0, 0, 0, 0.2, 0.2, 0.2, 0.0, 0.0])
WIND_X = np.array([0.0, 0, 0, 0, 0, 2.0, 3.0, 5.0, 0.0, 0.0])
MOTOR_TAU = np.array([0.0, 0, 0, 0, 0, 0, 0, 0, 0.02, 0.05])
# explicit loop gains (the paper's pattern), so the predictions below do not depend on the defaults file
G_SAT = G.replace(function="sat", boundary_layer=0.05, alpha_z_1_s=3.0, k_switch_z_m_s2=1.0, k_linear_z_1_s=2.0,
                  alpha_xy_1_s=1.5, k_switch_xy_m_s2=0.2, k_linear_xy_1_s=2.0)


@pytest.fixture(scope="module")
def fleet():
    n = MASS_RATIO.size
    plant = Stacked.broadcast(AF, n, mass_kg=AF.mass_kg * MASS_RATIO, linear_drag_N_s_m=DRAG,
                              motor_tau_s=MOTOR_TAU)
    wind = Wind(np.stack([WIND_X, 0 * WIND_X, 0 * WIND_X]))
    return simulate_batch(plant, G_SAT, duration_s=10.0, model=AF, wind=wind, record=True)


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_nominal_controller_on_off_nominal_mass_sags_by_the_predicted_amount(fleet):
    """The controller believes the nominal mass; the plant's mass differs. At equilibrium (s = -alpha e)
    the corrected altitude law (41) gives az = k7 sw(s) + k8 alpha7 e, which must supply the thrust
    deficit g (m/m_nom - 1): e = (|d| - k7)/(alpha7 k8) when |d| > k7 (outside the boundary layer), and
    the switching term absorbs it exactly when |d| < k7 (the sliding-mode point)."""
    g, sel = G_SAT, slice(0, 5)
    d = AF.gravity_m_s2 * (MASS_RATIO[sel] - 1.0)
    k7, a7, k8 = g.k_switch_z_m_s2, g.alpha_z_1_s, g.k_linear_z_1_s
    pred = np.sign(d) * np.maximum(np.abs(d) - k7, 0.0) / (a7 * k8)
    got = fleet.final_error_m[sel, 2]
    big = np.abs(d) > k7 + a7 * g.boundary_layer
    assert big.sum() >= 2
    np.testing.assert_allclose(got[big], pred[big], rtol=1e-3)
    assert np.all(np.abs(got[~big]) < 0.02)
    # the 2 % band is 0.2 m: the vehicles that sag more than that do not converge, the others do
    np.testing.assert_array_equal(fleet.converged[sel], np.abs(pred) < 0.2)
    assert fleet.diverged.sum() == 0


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_wind_through_linear_drag_displaces_by_the_predicted_amount(fleet):
    """Constant wind w along x, drag c: at rest the drag force is c w, and the position law needs
    ax = -k_sw + k_lin alpha e = -c w / m, so the vehicle settles downwind by (c w/m - k_sw)/(alpha k_lin)."""
    g, sel = G_SAT, slice(5, 8)
    d = DRAG[sel] * WIND_X[sel] / AF.mass_kg
    pred = np.maximum(d - g.k_switch_xy_m_s2, 0.0) / (g.alpha_xy_1_s * g.k_linear_xy_1_s)
    assert np.all(d > g.k_switch_xy_m_s2 + g.alpha_xy_1_s * g.boundary_layer)
    np.testing.assert_allclose(-fleet.final_error_m[sel, 0], pred, rtol=1e-2)
    assert np.abs(fleet.final_error_m[sel, 1:]).max() < 1e-3      # y and z unaffected by an x wind
    # the calm vehicles (no drag) are where the nominal one is, wind or not
    assert abs(fleet.final_error_m[0, 0]) < 1e-3


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_motor_lag_is_per_vehicle_and_grows_the_tracking_difference(fleet):
    """A longer rotor lag moves the trajectory further from the ideal-motor one (same plant otherwise)."""
    zi = fleet.log[:, LOG_COLUMNS.index("theta"), 0]
    dev = [np.abs(fleet.log[:, LOG_COLUMNS.index("theta"), k] - zi).max() for k in (8, 9)]
    assert 0.0 < dev[0] < dev[1]
    assert fleet.converged[[0, 8, 9]].all()


def test_wind_gust_phasor_matches_the_closed_form():
    rng = np.random.default_rng(1)
    n, k = 5, 4
    wind = Wind(rng.normal(size=(3, n)), rng.uniform(0.5, 1.0, (3, k, n)), rng.uniform(0.05, 2.0, (3, k, n)),
                rng.uniform(0, 2 * math.pi, (3, k, n)))
    dt = 1 / 250
    step = wind.start(dt)
    for i in range(2500):
        got = step()
        if i % 500 == 0 or i == 2499:
            want = wind.at(i * dt)
            for a in range(3):
                np.testing.assert_allclose(got[a], want[a], atol=1e-10)


def test_as_printed_altitude_law_diverges_and_is_flagged_not_raised():
    res = simulate_batch(Stacked.broadcast(AF, 2), G, duration_s=3.0, as_printed="altitude")
    assert not res.converged.any()
    assert res.diverged.all() or np.all(np.abs(res.final_error_m[:, 2]) > 1.0)
