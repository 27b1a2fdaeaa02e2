"""The offline model of a flight through an autopilot's inner loop (quadlink/sim/innerlag.py), the outer-loop
adaptation it shares with `quadlink fly` (quadlink/offboard/inner.adapt_outer_loop), and the gains tuned with
it (quadlink/gains/robust_inner.toml, the default of `fly --output attitude|rates`). Vehicle time only."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink.cli.fly import DEFAULT_GAINS, default_gains
from quadlink.control.protocol import Reference
from quadlink.control.registry import SELECTABLE, make_controller
from quadlink.core.frames import flip_vec
from quadlink.core.ops import ARRAY
from quadlink.core.params import load_airframe, load_gains
from quadlink.core.state import StateBatch, VehicleState
from quadlink.offboard import inner
from quadlink.sim.closedloop import hover_state
from quadlink.sim.innerlag import InnerLoopModel, ardupilot_inner, population, px4_inner, simulate_through

pytestmark = pytest.mark.unit
AF = load_airframe()


def test_model_errors_name_the_bad_value():
    with pytest.raises(ValueError, match="tau_rate_s.*-0.1"):
        InnerLoopModel("x", "px4", tau_rate_s=-0.1)
    with pytest.raises(ValueError, match="'betaflight'"):
        InnerLoopModel("x", "betaflight")
    with pytest.raises(ValueError, match="inner_output.*'wrench'"):
        make_controller("smc-inner", AF, load_gains("paper"), inner_output="wrench")
    assert "smc-inner" not in SELECTABLE            # an offline plant model, not a --controller choice


def test_reported_response_is_what_fly_builds_from_the_same_parameters():
    m = ardupilot_inner()
    r = m.response(AF)
    assert r.kind == "ardupilot" and all(s == "vehicle" for s in r.sources.values())
    assert r.tau_att_s == pytest.approx(0.15)                     # ATC_INPUT_TC (offboard/inner.py)
    p = px4_inner(roll_p=4.0).response(AF)
    assert p.tau_att_s == pytest.approx(0.25) and p.sources["MC_ROLL_P"] == "vehicle"


def _roll_step(model, phi_sp=0.1, t_end=1.0):
    """The inner model alone: hold the attitude setpoint (phi_sp, 0, 0); roll angle vs time (no translation
    loop: the controller's position loop is bypassed by a constant attitude reference)."""
    ctl = make_controller("smc-inner", AF, load_gains("paper"), inner=model, inner_output="attitude")
    x = hover_state(5.0)
    st = VehicleState.from_model(x)
    ctl.reset(st, Reference((0.0, 0.0, 5.0)))
    smc = ctl.smc
    smc.update_position = lambda state: (phi_sp, 0.0, 0.0, AF.weight_N)
    smc.update_attitude = lambda *a: None
    smc.attitude_ref = (phi_sp, 0.0, 0.0)
    dt, phi, p = 1.0 / 250.0, 0.0, 0.0
    out = []
    for i in range(int(t_end / dt)):
        x[0], x[1] = phi, p
        cmd = ctl.update(VehicleState.from_model(x), Reference((0.0, 0.0, 5.0)), i * dt)
        pdot = cmd.torque_N_m[0] * ctl.c.b1          # the roll row of eq (21) at zero rates
        p += dt * pdot
        phi += dt * p
        out.append(phi)
    return np.array(out), dt


def test_px4_attitude_response_is_the_closed_form_second_order_one():
    """P attitude (k) on a first-order rate loop (tau_r): phi'' = (k (phi_sp - phi) - phi') / tau_r, i.e.
    w_n^2 = k / tau_r, 2 zeta w_n = 1 / tau_r; the discrete loop (250 Hz) follows the closed form."""
    m = px4_inner()
    phi, dt = _roll_step(m)
    wn = math.sqrt(m.k_att_1_s / m.tau_rate_s)
    zeta = 1.0 / (2.0 * m.tau_rate_s * wn)
    assert 0.5 < zeta < 1.0                           # PX4's defaults on the OS4: underdamped, ~3 % overshoot
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    t = (np.arange(phi.size) + 1) * dt
    exact = 0.1 * (1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta * zeta) * np.sin(wd * t)))
    assert np.abs(phi - exact).max() < 0.03 * 0.1
    t63 = (np.argmax(phi >= 0.632 * 0.1) + 1) * dt
    tau = m.response(AF).tau_att_s                    # what quadlink's outer loop is told: 1 / MC_ROLL_P
    assert tau <= t63 <= tau + m.tau_rate_s


def test_ardupilot_shaping_follows_its_time_constant_and_acceleration_limit():
    m = ardupilot_inner()
    ap, dt = _roll_step(m)
    t63 = (np.argmax(ap >= 0.632 * 0.1) + 1) * dt
    assert m.shape_tau_s <= t63 <= m.response(AF).tau_att_s + 2.0 * m.tau_rate_s
    big, _ = _roll_step(ardupilot_inner(accel_max_cdeg_s2=2000.0), phi_sp=0.5, t_end=1.5)
    # 20 deg/s^2: the shaped target's rate grows at most that fast, so from rest the target (and the vehicle,
    # which follows it) is at most a t^2 / 2 in
    a = math.radians(20.0)
    t = (np.arange(big.size) + 1) * dt
    assert np.all(big <= 0.5 * a * t * t + 1e-3) and big[-1] > 0.3


def test_hover_at_the_target_is_an_equilibrium_through_every_inner_loop():
    for m in population():
        for out in ("attitude", "rates"):
            ctl = make_controller("smc-inner", AF, load_gains("robust_inner"), inner=m, inner_output=out)
            st = VehicleState.from_model(hover_state(5.0, 1.0, 2.0))
            ref = Reference((1.0, 2.0, 5.0))
            ctl.reset(st, ref)
            for i in range(3):
                cmd = ctl.update(st, ref, i / 250.0)
            assert cmd.thrust_N == pytest.approx(AF.weight_N, rel=1e-9)
            assert max(abs(v) for v in cmd.torque_N_m) < 1e-12


def test_batch_equals_scalar():
    g, m = load_gains("robust_inner"), ardupilot_inner()
    n = 3
    cs = make_controller("smc-inner", AF, g, inner=m, inner_output="rates")
    ca = make_controller("smc-inner", AF, g, inner=m, inner_output="rates", ops=ARRAY)
    x = hover_state(1.0)
    x[2], x[11] = 0.1, 0.5
    xs, xa = VehicleState.from_model(x), StateBatch.from_model([np.full(n, v) for v in x])
    rs, ra = Reference((2.0, 1.0, 3.0)), Reference(tuple(np.full(n, v) for v in (2.0, 1.0, 3.0)))
    cs.reset(xs, rs)
    ca.reset(xa, ra)
    for i in range(40):
        a, b = cs.update(xs, rs, i / 250.0), ca.update(xa, ra, i / 250.0)
    np.testing.assert_allclose(b.thrust_N, a.thrust_N, rtol=1e-12)
    np.testing.assert_allclose(np.array(b.torque_N_m), np.array(a.torque_N_m)[:, None] * np.ones(n), atol=1e-12)


def test_adaptation_is_the_one_fly_uses():
    """adapt_outer_loop wraps the references with the reported lag and limits the x/y bandwidth."""
    g = load_gains("robust_inner")
    ctl = make_controller("smc-inner", AF, g, inner=ardupilot_inner(), inner_output="attitude")
    ad = ctl.adaptation
    resp = ardupilot_inner().response(AF)
    lag = inner.reference_lag_s(resp, "attitude", g.attitude_filter_wn_rad_s, ad.k_att_1_s, large=True)
    assert ad.reference_lag_s == pytest.approx(lag, abs=1.0 / 250.0)
    assert isinstance(ctl.smc.shape_xy, inner.LaggedReference) and ad.xy_gain_scale <= 1.0
    assert ctl.smc.gains.alpha_xy_1_s == pytest.approx(g.alpha_xy_1_s * ad.xy_gain_scale)


def test_fly_defaults_are_the_robust_law_for_every_output():
    assert DEFAULT_GAINS == {"actuator": "robust", "attitude": "robust_inner", "rates": "robust_inner"}
    for out in ("attitude", "rates"):
        g = default_gains(out)
        assert g.law == "eso" and g.function == "sat"


@pytest.mark.slow
@pytest.mark.parametrize("model", [px4_inner(), ardupilot_inner()], ids=["px4", "ardupilot"])
def test_inner_lag_aware_gains_and_adaptation_are_what_settle_the_step(model):
    """Judged in vehicle time: the attitude-output (3, -2, -4) step through the autopilot model. With the defaults
    (robust_inner.toml) and the outer loop adapted to the reported response (as `quadlink fly` does), x and y
    settle within 1.6x the offline `quadlink simulate` settling of the step with the paper's gains (2.40 / 2.38 s,
    bench/matrix.py's reference); without the adaptation they creep in (> 1.6x); with robust.toml (tuned against
    the paper's attitude SMC) they limit-cycle. Overshoot here <= 6 % (this model: PX4 5.1 %, ArduPilot 1.1 %;
    flown on the bundled personalities 0.1 / 2.5 %, docs/control.md)."""
    tgt = flip_vec((3.0, -2.0, -4.0))
    off = {"x": 2.40, "y": 2.38}
    good = simulate_through(model, "attitude", default_gains("attitude"), tgt, 10.0)
    for a in off:
        assert good.overshoot_pct[a][0] <= 6.0
        assert good.settling_s[a][0] <= 1.6 * off[a]
    # The two controls fly 6 s, not 10: a run that settles by 3.8 s (1.6x) and stays settled gives the same
    # settling time cut at 6 s, so a 6 s run passes these "> 1.6x" / "not all settled" checks only where the 10 s
    # run does (measured: the same 4.18 / 3.86 s unadapted x settling at 6 and 10 s, px4 / ardupilot; robust.toml
    # unsettled or later than 5.2 s in both). ~1 s of CPU each.
    fixed = simulate_through(model, "attitude", default_gains("attitude"), tgt, 6.0, adapt=False)
    assert max(fixed.settling_s[a][0] / off[a] for a in off) > 1.6
    bad = simulate_through(model, "attitude", load_gains("robust").replace(function="sat"), tgt, 6.0)
    assert not all(np.isfinite(bad.settling_s[a][0]) and bad.settling_s[a][0] <= 1.6 * off[a] for a in off)
