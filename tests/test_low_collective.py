"""Low collective (issue 10's overshoot tail, kind C): the tilt held (Gains.tilt_hold_thrust_fraction,
quadlink/control/tilthold.py) and the thrust scale not learnt (Gains.observer_kappa_min_thrust_fraction,
quadlink/control/observer.py) while the z law asks almost no thrust. Both off (0) by default.

Physics. (1) A scripted vehicle whose rotors give 0.6 g while the controller believes U1 = 0 (what the roll/pitch
torques make an attitude-priority mixer keep): off, kappa_hat integrates that thrust to its clamp 2.0 in < 0.75 s;
with the fraction it does not move at all, and it still finds a wrong thrust gain while the thrust counts.
(2) Issue 10's run 123#623 (0.47 kg, T/W 2.36, 19 ms motors, 2.9 m/s wind, S8_R0 + xy_brake_plan_hold 1 +
xy_brake_after_z_fraction 0.9): off, the z law asks U1 = 0 for 0.75 s while the x/y braking swings the tilt, the
mixer keeps the rotors at 3-6 N (hover 4.6 N) and the vehicle passes its target by 4.9 % (z) and 5.3 % (y); the tilt
held below 0.3 g: < 1 % on every axis. (3) The mechanism, scripted: a vehicle that follows its attitude reference
exactly is put 1 m above its vertical reference (the z law asks ~0 thrust) while circling its x/y reference (the x/y
demand's direction turns once a second): off, the tilt command swings through tilt_max and the attitude-priority mixer
gives the rotors 1.2-6.4 N for the torques while 0.1-0.3 N is asked; held, a vehicle at rest at its held attitude
needs no torque, so the mixer gives exactly the U1 asked -- until HOLD_MAX_S, when the command passes again.
Removing either mechanism (or the bound) fails its test.
"""

from pathlib import Path

import numpy as np
import pytest

from batchcheck import assert_batch_equals_scalar
from quadlink.control.controller import SMCController
from quadlink.control.observer import KAPPA_MAX, ThrustScaleObserver
from quadlink.control.tilthold import HOLD_MAX_S
from quadlink.core.mixer import mix
from quadlink.core.model import coefficients
from quadlink.core.params import Gains, load_airframe, load_gains
from quadlink.sim.batch import simulate_batch
from quadlink.studies.montecarlo import Scenario, sample

AF = load_airframe()
BENCH = Path(__file__).resolve().parents[1] / "bench" / "gains_front"
BASE = load_gains(BENCH / "S8_R0.toml").replace(xy_brake_plan_hold=1.0, xy_brake_after_z_fraction=0.9)
DT, G = 1.0 / 250.0, 9.81
FIELDS = ("tilt_hold_thrust_fraction", "observer_kappa_min_thrust_fraction")


@pytest.mark.parametrize("name", FIELDS)
def test_off_by_default(name):
    assert Gains.__dataclass_fields__[name].default == 0.0
    for bundled in ("paper", "tuned", "robust_inner"):
        assert getattr(load_gains(bundled), name) == 0.0
    assert getattr(load_gains("robust"), name) == (0.3 if name == "tilt_hold_thrust_fraction" else 0.0)  # S9_D
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match=name):
            BASE.replace(**{name: bad})


def _kappa_run(fraction, kappa_true=1.25, idle_g=0.6):
    """kappa_hat per tick of a vehicle hovering on its estimate for 2 s, then 0.75 s at U1 = 0 believed while its
    rotors give idle_g x g (the mixer's torque floor), then hovering again for 2 s."""
    obs = ThrustScaleObserver(15.6, DT, G, min_thrust_fraction=fraction)
    obs.reset(0.0)
    v, out = 0.0, []
    for k in range(int(4.75 / DT)):
        k_hat = obs.correct(v)
        out.append(k_hat)
        zero = 2.0 <= k * DT < 2.75
        f = 0.0 if zero else G / k_hat                  # hover with what the estimate says
        obs.predict(f)
        v += DT * ((idle_g * G if zero else kappa_true * f) - G)
    return np.array(out)


def test_kappa_does_not_learn_at_zero_collective():
    t = np.arange(len(_kappa_run(0.0))) * DT
    off, on = _kappa_run(0.0), _kappa_run(0.3)
    before = t < 2.0
    np.testing.assert_array_equal(off[before], on[before])        # in the band: the same estimate, bit for bit
    assert on[int(2.0 / DT)] == pytest.approx(1.25, abs=1e-4)
    zero = (t >= 2.0 + DT) & (t <= 2.75)
    assert off[zero].max() == KAPPA_MAX                            # off: the idle thrust read as a thrust scale
    assert np.ptp(on[zero]) == 0.0                                  # on: not a digit moves
    assert abs(on[t > 4.0] - 1.25).max() < 1e-3                     # and it is right when the thrust counts again
    assert abs(off[(t > 2.8) & (t < 3.0)] - 1.25).min() > 0.1       # off is still wrong 0.05-0.25 s later


def test_kappa_fraction_still_finds_a_wrong_thrust_gain():
    """In the band the estimate is the observer's (tests/test_laws.py): a hover throttle 25 % low -> 0.8."""
    obs = ThrustScaleObserver(10.0, DT, G, min_thrust_fraction=0.3)
    obs.reset(0.0)
    v = 0.0
    for _ in range(1000):
        f = G / max(obs.correct(v), 0.5)
        obs.predict(f)
        v += DT * (0.8 * f - G)
    assert obs.kappa == pytest.approx(0.8, abs=1e-6)


def _fly_623(**fields):
    """Run 623 of `quadlink montecarlo --vary mass=0.3,inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 3,1 --seed 123`
    (run i depends only on (seed, i)); returns the overshoot [%] per axis."""
    sc = Scenario(airframe=AF, gains=BASE, vary=(("mass", 0.3), ("inertia", 0.3), ("motor_tau", 0.02),
                                                 ("omega_max", 0.1)), wind_mean_m_s=3.0, wind_gust_m_s=1.0, seed=123)
    plant, wind, params = sample(sc, 623, 624)
    assert params["mass_kg"][0] == pytest.approx(0.467, abs=1e-3)            # the vehicle this test is about
    assert params["motor_tau_s"][0] == pytest.approx(0.019, abs=1e-3)
    res = simulate_batch(plant, BASE.replace(**fields), (10.0, 10.0, 10.0), 10.0, model=sc.airframe, wind=wind,
                         hold_s=1.0)
    assert bool(res.converged[0])
    return {a: float(res.overshoot_pct[a][0]) for a in "xyz"}


def test_tilt_held_at_low_collective_keeps_the_braking():
    off = _fly_623()
    assert off["z"] > 3.0 and off["y"] > 3.0                       # the mixer's floor: z cannot brake, y drifts
    on = _fly_623(tilt_hold_thrust_fraction=0.3)
    assert max(on.values()) < 1.0, on


def test_batch_equals_scalar_with_per_vehicle_fractions():
    """A light vehicle with slow motors (its [10,10,10] climb brakes below 0.3 g) and a heavy one, each its own
    fractions, in one batch reproduce each scalar flight."""
    light = AF.__class__(**{**AF.__dict__, "mass_kg": 0.45, "motor_tau_s": 0.02})
    heavy = AF.__class__(**{**AF.__dict__, "mass_kg": 0.85, "motor_tau_s": 0.02})
    gs = [BASE.replace(tilt_hold_thrust_fraction=0.3, observer_kappa_min_thrust_fraction=0.3),
          BASE.replace(tilt_hold_thrust_fraction=0.0, observer_kappa_min_thrust_fraction=0.2)]
    assert_batch_equals_scalar([light, heavy], gs, (10.0, 10.0, 10.0), 4.0)


def _scripted(fraction, seconds=2.0):
    """(t, phi_c, theta_c [rad], U1 asked, the mixer's collective [N]) per tick of the scripted vehicle of (3):
    on its x/y reference at z = 0 for 1 s (heading for (4, 0, 0)), then 1 m above it circling at 0.5 m, 1 turn/s."""
    ctl = SMCController(AF, BASE.replace(tilt_hold_thrust_fraction=fraction), 250.0)
    c = coefficients(AF)
    st = [0.0] * 12
    ctl.start(st, (4.0, 0.0, 0.0), 0.0)
    out = []
    for k in range(int(seconds / DT)):
        t, sx = k * DT, ctl.shape_xy
        if k:                                          # the attitude of the filtered reference, at its rates
            (st[0], st[2]), (st[1], st[3]) = ctl.attitude_ref[:2], ctl.rate_command[:2]
        w, r = 2.0 * np.pi, (0.5 if t >= 1.0 else 0.0)
        st[8], st[9] = sx.rx + r * np.cos(w * t), sx.vx - r * w * np.sin(w * t)
        st[10], st[11] = sx.ry + r * np.sin(w * t), sx.vy + r * w * np.cos(w * t)
        st[6] = 1.0 if t >= 1.0 else 0.0
        u = ctl.step(st, 0.0)
        rotors = mix(*u, c)
        out.append((t, ctl.attitude_cmd[0], ctl.attitude_cmd[1], u[0],
                    c.thrust_coeff_N_s2 * sum(x * x for x in rotors)))
    return np.array(out)


def test_tilt_held_at_low_collective_costs_no_collective():
    off, on = _scripted(0.0), _scripted(0.3)
    t = on[:, 0]
    low = (t >= 1.0) & (t < 1.0 + HOLD_MAX_S - 2 * DT)
    assert (on[low, 3] < 0.3).all() and (off[low, 3] < 0.3).all()             # the z law asks ~0 thrust
    swing = np.degrees(np.ptp(off[low, 1]) + np.ptp(off[low, 2]))
    assert swing > 60.0                                                       # off: the tilt chases the x/y demand
    assert (off[low, 4] - off[low, 3]).min() > 1.0                           # ... and the mixer pays in collective
    k0 = int(np.argmax(low)) - 1                                              # the last tick in the band
    assert (on[low, 1] == on[k0, 1]).all() and (on[low, 2] == on[k0, 2]).all()   # held, bit for bit
    assert abs(on[low, 4] - on[low, 3]).max() < 1e-6                          # no torque: the collective asked
    after = t >= 1.0 + HOLD_MAX_S + 2 * DT                                    # the bound: the command passes again
    assert np.degrees(np.ptp(on[after, 1]) + np.ptp(on[after, 2])) > 30.0
