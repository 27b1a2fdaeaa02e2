"""A step from the ground is sent level until the vehicle has lifted off, and its references restart when it stays
there (quadlink/offboard/liftoff.py).

The flight: RotorPy's px4_sihsim_quadx (RotorPy's attitude PD on a 1 kg vehicle with 50 ms motors; its allocator
clips the rotor forces, so a tilt asked of a vehicle the ground holds flat takes the collective away), lockstep over
UDP (vehicle time). Before the guard it sat 2.2-2.7 s on the ground at setpoints up to 0.87 (hover 0.49) on every
tilting step of the matrix (this step: lifted off 2.23 s after it started); with it, 0.66 s (the guard trips after
0.2 s of lifting thrust on the ground, its 50 ms motors and the tilt it already had take the rest; the bundled vehicles
lift off 0.26-0.4 s after the step starts).
"""
from __future__ import annotations

import numpy as np
import pytest

from quadlink.control import make_controller
from quadlink.core.model import Z, hover_state
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard import liftoff
from quadlink.offboard.liftoff import PINNED_S, STUCK_MARGIN_M, LiftoffGuard
from quadlink.offboard.loop import LIFTOFF_M, PHASE_CODE


class _Flight:
    def __init__(self):
        self.ctl = make_controller("smc", load_airframe(), load_gains("robust_inner"), 250.0, output="attitude")
        self.said: list = []

    def say(self, text):
        self.said.append(text)


def _ground(z=0.0):
    st = hover_state(z, 0.0, 0.0, 0.0)
    st[Z] = z
    return st


def _ask(f, u1_N):
    f.ctl.u = (u1_N, 0.0, 0.0, 0.0)


@pytest.mark.unit
def test_sent_level_once_pinned_to_the_ground_until_lift_off_then_off_for_the_leg():
    f, g = _Flight(), LiftoffGuard()
    f.dt = 0.004
    st = _ground()
    w = f.ctl.airframe.weight_N
    f.ctl.start(st, (3.0, 2.0, 4.0), 0.0)
    _ask(f, 1.1 * w)                                   # below the lifting force: not pinned, however long
    assert not any(g.check(f, st, LIFTOFF_M) for _ in range(200))
    n = 0
    while True:                                        # 1.5 x the weight, with dips below the lifting force: counted
        _ask(f, (1.5 if n % 3 else 1.0) * w)
        if g.check(f, st, LIFTOFF_M):
            break
        n += 1
        f.ctl.filt_theta.r = 0.2
    assert n * f.dt * 2 / 3 == pytest.approx(PINNED_S, abs=2 * f.dt)
    assert f.ctl.filt_theta.r == 0.0 and len(f.said) == 1
    _ask(f, 0.5 * w)                                   # once pinned: level until it has lifted off, whatever U1
    assert g.check(f, _ground(0.03), LIFTOFF_M) is True
    assert g.check(f, _ground(LIFTOFF_M + 1e-3), LIFTOFF_M) is False          # lifted off
    _ask(f, 1.5 * w)
    assert not any(g.check(f, st, LIFTOFF_M) for _ in range(200))           # back down in the same leg: off
    assert any(g.check(f, st, LIFTOFF_M + 1.0) for _ in range(200))         # a new leg from the ground
    assert g.check(f, st, None) is False and g.restarts == 0
    assert liftoff.LIFTOFF_M == LIFTOFF_M


@pytest.mark.unit
def test_a_vehicle_that_leaves_the_ground_is_never_pinned():
    f, g = _Flight(), LiftoffGuard()
    f.dt = 0.004
    _ask(f, 2.0 * f.ctl.airframe.weight_N)
    for k in range(400):                                # 1 mm per tick: 1 cm after 0.04 s, 5 cm after 0.2 s
        assert g.check(f, _ground(1e-3 * k), LIFTOFF_M) is False


@pytest.mark.unit
def test_references_restart_from_a_vehicle_left_behind_on_the_ground():
    f, g = _Flight(), LiftoffGuard()
    f.dt = 0.004
    st = _ground()
    f.ctl.start(st, (0.0, 0.0, 4.0), 0.0)
    for n in range(2000):                                    # the z reference runs off, the vehicle stays
        f.ctl.update_position(st)
        f.ctl.u = (1.5 * f.ctl.airframe.weight_N,) + f.ctl.u[1:]
        if f.ctl.position_ref[6] - st[Z] > STUCK_MARGIN_M:
            break
        g.check(f, st, LIFTOFF_M)
        assert g.restarts == 0
    assert 0 < n < 1999 and g.level
    assert g.check(f, st, LIFTOFF_M) and g.restarts == 1 and len(f.said) == 2
    f.ctl.update_position(st)
    assert f.ctl.position_ref[6] - st[Z] < 0.05                         # it starts again from the vehicle
    with pytest.raises(ValueError):
        LiftoffGuard(float("nan"))


@pytest.mark.process
def test_rotorpy_vehicle_that_cannot_tilt_on_the_ground_lifts_off(tmp_path):
    pytest.importorskip("rotorpy", reason="RotorPy not installed: pip install 'quadlink[rotorpy]' (in the test extra)")
    from testkit import flightmatrix as fm
    case = fm.Case("px4", "attitude", "2,0,-2", vehicle_args=("--physics", "rotorpy", "--rotorpy-vehicle",
                   "px4_sihsim_quadx", "--rotorpy-hz", "250"), fly_args=("--no-plots", "--hold", "0.5"))
    o = fm.run_case(case, tmp_path / "flight", timeout_s=240.0)
    assert o.rc == 0, o.log_tail
    z = np.load(tmp_path / "flight" / "internals.npz")
    cols, log = list(z["columns"]), z["log"]
    step = log[log[:, cols.index("phase")] == PHASE_CODE["step"]]
    t, zz = step[:, cols.index("t")], step[:, cols.index("z")]
    up = np.flatnonzero(zz > zz[0] + LIFTOFF_M)
    assert up.size, "never lifted off"
    assert t[up[0]] - t[0] < 1.0, f"lifted off {t[up[0]] - t[0]:.2f} s after the step started"
