"""The z reference's delay per step (quadlink/offboard/inner.py, z_lag="step", what `quadlink fly` uses with the
attitude/rates outputs): the z reference is delayed by a share of the x/y inner-loop lag that grows with the
step's horizontal move (none for a vertical step, half the lag from 1 m on), chosen at each new target and kept
through a restart toward the same target (a stall: freeze.recover fills the delay lines). Before, z was always
delayed by the whole x/y lag: a vertical step on the ArduPilot personality sat on the ground for 0.41 s and its z
settled 1.42 x offline (now 1.22 x; docs/history/flying-real-vehicles-sessions.md 11.4)."""
from __future__ import annotations

import pytest

from quadlink.control.controller import SMCController
from quadlink.core.params import load_airframe, load_gains
from quadlink.offboard import inner
from testkit import flightmatrix as fm

AF = load_airframe()
AP = inner.response_from_params("ardupilot", {}, AF)


def _ctl(z_lag):
    g = load_gains("robust_inner")
    ctl = SMCController(AF, g, 250.0, output="attitude")
    ad = inner.adapt_outer_loop(ctl, g, AP, "attitude", z_lag=z_lag)
    return ctl, ad


def _start(ctl, target, state=None):
    st = state or [0.0] * 12
    ctl.start(st, target, 0.0)
    ctl.update_position(st)                      # the first tick after the start chooses the delay
    return ctl.shape_z.lag_s


def test_share_grows_with_the_horizontal_move():
    assert inner.z_lag_share(0.0) == 0.0
    assert inner.z_lag_share(0.5) == pytest.approx(0.5 * inner.Z_LAG_SHARE)
    assert inner.z_lag_share(1.0) == inner.z_lag_share(14.0) == inner.Z_LAG_SHARE
    with pytest.raises(ValueError, match="z_lag"):
        _ctl("sometimes")


def test_delay_chosen_per_target_and_kept_on_a_restart_toward_it():
    ctl, ad = _ctl("step")
    dt = ctl.dt
    assert _start(ctl, (0.0, 0.0, 5.0)) == 0.0                           # vertical step: no delay
    assert ctl.shape_xy.lag_s == pytest.approx(ad.reference_lag_s, abs=dt)   # x/y keep the whole lag
    half = _start(ctl, (3.0, 2.0, 4.0))
    assert half == pytest.approx(inner.Z_LAG_SHARE * ad.reference_lag_s, abs=dt)
    # a restart toward the same target from elsewhere (after a stall) keeps the delay it was flying with
    mid = [0.0] * 12
    mid[6], mid[8], mid[10] = 2.0, 2.9, 1.95
    assert _start(ctl, (3.0, 2.0, 4.0), mid) == half
    # a new target 0.1 m away horizontally (a vertical leg from there): almost none
    assert _start(ctl, (3.0, 2.1, 8.0), mid) <= 0.15 * ad.reference_lag_s


def test_the_offline_model_keeps_the_whole_lag():
    ctl, ad = _ctl("full")
    assert _start(ctl, (0.0, 0.0, 5.0)) == pytest.approx(ad.reference_lag_s, abs=ctl.dt)


def test_vertical_step_on_ardupilot_lifts_off_at_once(tmp_path):
    """Lockstep (vehicle time): the ArduPilot attitude (0, 0, -5) step's z settles within 1.3 x offline (1.42 x
    with the whole lag: fails; 1.22 x now) without overshoot."""
    case = fm.Case("ardupilot", "attitude", "0,0,-5", fly_args=("--no-plots",))
    o = fm.judge(fm.run_case(case, tmp_path / "flight"), max_settling_ratio=1.3)
    assert o.ok, f"{case.name}: {o.failures}\n{o.log_tail}"
    assert o.metrics["z"]["overshoot_pct"] < 1.0
