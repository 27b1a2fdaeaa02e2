"""The output registry (quadlink.outputs): for each output the client's encoder and the vehicle's decoder are
inverses over a real UDP socket pair, each takes the Command of the controller stage it names, and each refusal
rule answers in one line."""
from __future__ import annotations

import math

import pytest

from quadlink import autopilots, outputs
from quadlink.control.protocol import COMMAND_OF_OUTPUT, OUTPUT_STAGES, BodyWrench, ThrustAttitude, ThrustRates
from quadlink.core.params import load_airframe
from quadlink.link import MavConnection
from quadlink.link import mavlink as ml
from quadlink.offboard import detect

AF = load_airframe()
# the client's T_max = m g / hover throttle, the hover throttle as the bundled vehicle reports it
T_MAX_N = AF.weight_N / AF.hover_throttle
# float32 on the wire: a quaternion component carries ~6e-8 relative error, angles ~1e-7 rad
ANGLE_TOL_RAD, THRUST_TOL_N = 1e-6, 1e-5

COMMANDS = {
    "attitude": [ThrustAttitude(AF.weight_N, (0.0, 0.0, 0.0)), ThrustAttitude(7.3, (0.31, -0.22, 2.9)),
                 ThrustAttitude(4.0, (-0.5, 0.4, -3.0))],
    "rates": [ThrustRates(AF.weight_N, (0.0, 0.0, 0.0)), ThrustRates(6.1, (1.5, -0.7, 0.25)),
              ThrustRates(3.3, (-4.0, 2.0, -1.0))],
    "actuator": [BodyWrench(AF.weight_N, (0.0, 0.0, 0.0)),
                 BodyWrench(0.6 * AF.thrust_max_N, (0.2 * AF.torque_max_roll_N_m, -0.4 * AF.torque_max_roll_N_m,
                                                    0.1 * AF.torque_max_yaw_N_m))],
}


@pytest.fixture
def link():
    rx = MavConnection("udpin:127.0.0.1:0", 1, 1)
    tx = MavConnection(f"udpout:127.0.0.1:{rx.local_address[1]}", 245, 191)
    try:
        yield tx, rx
    finally:
        tx.close()
        rx.close()


def _receive(rx, type_, timeout_s=2.0):
    import time
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        for m in rx.poll(0.05):
            if m.get_type() == type_:
                return m
    raise AssertionError(f"no {type_} within {timeout_s} s")


def _wrapped(a):
    return math.atan2(math.sin(a), math.cos(a))


def _close(cmd, got):
    assert type(got) is type(cmd)
    assert abs(got.thrust_N - cmd.thrust_N) < THRUST_TOL_N, (cmd, got)
    if isinstance(cmd, ThrustAttitude):
        for a, b in zip(cmd.attitude_rad, got.attitude_rad):
            assert abs(_wrapped(a - b)) < ANGLE_TOL_RAD, (cmd, got)
    elif isinstance(cmd, ThrustRates):
        assert got.rates_rad_s == pytest.approx(cmd.rates_rad_s, abs=ANGLE_TOL_RAD)
    else:
        assert got.torque_N_m == pytest.approx(cmd.torque_N_m, abs=1e-6)


@pytest.mark.parametrize("name", outputs.OUTPUT_NAMES)
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_encoder_then_vehicle_decoder_is_the_identity_over_udp(link, name, autopilot):
    tx, rx = link
    spec = outputs.get(name)
    assert spec.stage in OUTPUT_STAGES
    profile = autopilots.by_name(autopilot)
    t_max = T_MAX_N if spec.hover_scaled else AF.thrust_max_N
    enc = outputs.Encoder(name, tx.mav, 1, 1, AF, t_max)
    for i, cmd in enumerate(COMMANDS[name]):
        assert isinstance(cmd, COMMAND_OF_OUTPUT[spec.stage])       # the stage the controller stops at
        tx.send(enc.fill(1000 + i, cmd))
        m = _receive(rx, spec.message)
        got_spec, got, thrust = outputs.decode_setpoint(m, AF, profile)
        assert got_spec is spec
        _close(cmd, got)
        assert 0.0 <= enc.thrust <= 1.0
        if spec.hover_scaled:
            assert thrust == pytest.approx(cmd.thrust_N / T_MAX_N, abs=1e-6)


def test_hover_thrust_goes_out_as_the_hover_throttle(link):
    """Physics check of the thrust scaling: thrust = m g sent as SET_ATTITUDE_TARGET.thrust is the vehicle's
    hover throttle, and the vehicle turns it back into m g."""
    tx, rx = link
    enc = outputs.Encoder("attitude", tx.mav, 1, 1, AF, T_MAX_N)
    tx.send(enc.fill(5, ThrustAttitude(AF.weight_N, (0.0, 0.0, 0.0))))
    m = _receive(rx, "SET_ATTITUDE_TARGET")
    assert m.thrust == pytest.approx(AF.hover_throttle, abs=1e-6)
    assert m.type_mask == outputs.TYPE_MASK_ATTITUDE and tuple(m.q) == pytest.approx((1, 0, 0, 0), abs=1e-7)
    _spec, cmd, _t = outputs.decode_setpoint(m, AF, autopilots.by_name("px4"))
    assert cmd.thrust_N == pytest.approx(AF.weight_N, rel=1e-6)


def test_decoder_applies_the_profiles_rules():
    mav = ml.MAVLink(None, 245, 191)
    px4, ap = autopilots.by_name("px4"), autopilots.by_name("ardupilot")

    def wire(m):
        return mav.decode(bytearray(m.pack(mav)))
    partial = wire(mav.set_attitude_target_encode(0, 1, 1, 128 | 4, [1, 0, 0, 0], 0.5, 0.1, 0.0, 0.5))
    spec, cmd, _ = outputs.decode_setpoint(partial, AF, px4)             # PX4: roll+pitch rates, yaw ignored
    assert spec.name == "rates" and cmd.rates_rad_s[2] == 0.0
    with pytest.raises(outputs.Rejected, match="all three body rates"):
        outputs.decode_setpoint(partial, AF, ap)
    negative = wire(mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, -0.5))
    with pytest.raises(outputs.Rejected, match=r"outside \[0, 1\]"):
        outputs.decode_setpoint(negative, AF, px4)
    _s, cmd, _ = outputs.decode_setpoint(negative, AF, ap)               # ArduPilot thrust mode: [-1, 1] -> 0 N
    assert cmd.thrust_N == 0.0
    _s, cmd, thrust = outputs.decode_setpoint(wire(mav.set_attitude_target_encode(
        0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.75)), AF, ap, thrust_is_thrust=False)
    assert math.isnan(cmd.thrust_N) and thrust == 0.75                   # climb-rate mode: thrust is not force
    for mask, why in ((64, "throttle-ignore"), (32, "THRUST_BODY_SET"), (128 | 3, "neither attitude")):
        with pytest.raises(outputs.Rejected, match=why):
            outputs.decode_setpoint(wire(mav.set_attitude_target_encode(0, 1, 1, mask, [1, 0, 0, 0], 0, 0, 0,
                                                                        0.5)), AF, px4)
    with pytest.raises(outputs.Rejected, match="unit length"):
        outputs.decode_setpoint(wire(mav.set_attitude_target_encode(0, 1, 1, 7, [2, 0, 0, 0], 0, 0, 0, 0.5)), AF,
                                px4)
    with pytest.raises(outputs.Rejected, match="group 2"):
        outputs.decode_setpoint(wire(mav.set_actuator_control_target_encode(0, 2, 1, 1, [0.0] * 8)), AF, px4)


def test_encoder_never_writes_a_non_finite_command():
    mav = ml.MAVLink(None, 245, 191)
    enc = outputs.Encoder("rates", mav, 1, 1, AF, T_MAX_N)
    good = bytes(enc.fill(1, ThrustRates(5.0, (0.1, 0.2, 0.3))).pack(mav))
    with pytest.raises(ValueError, match="non-finite rates setpoint"):
        enc.fill(2, ThrustRates(5.0, (0.1, math.nan, 0.3)))
    assert bytes(enc.msg.pack(mav))[10:] == good[10:]                   # payload unchanged (seq differs)
    with pytest.raises(ValueError, match="output must be one of attitude, rates, actuator"):
        outputs.get("torque")


def _vehicle(ap, version=None, caps=None, sim=False):
    v = detect.Vehicle(ap, 1, 1, 2, version=version, capabilities=caps)
    v.bundled_sim = sim
    return v


def test_refusal_rules_are_one_line_reasons():
    cases = [("px4", (1, 15, 0), 0xFFFF, False), ("px4", (1, 13, 3), 1024 | 64, False), ("px4", None, None, False),
             ("px4", (1, 13, 3), 0, False), ("ardupilot", (4, 5, 0), 0xFFFF, False), ("px4", (1, 15, 0), 0, True),
             ("ardupilot", (4, 5, 0), 0, True)]
    accepted = {}
    for ap, version, caps, sim in cases:
        v = _vehicle(ap, version, caps, sim)
        for name in outputs.OUTPUT_NAMES:
            why = outputs.get(name).refusal(v)
            accepted[(ap, version, caps, sim, name)] = why is None
            if why is not None:
                assert "\n" not in why and f"--output {name}" in why.replace("attitude/rates", name), why
    # actuator: only the bundled vehicle and PX4 <= 1.13 advertising bit 1024
    assert [k[:4] for k, ok in accepted.items() if ok and k[4] == "actuator"] == [
        ("px4", (1, 13, 3), 1024 | 64, False), ("px4", (1, 15, 0), 0, True), ("ardupilot", (4, 5, 0), 0, True)]
    # attitude/rates: refused only where AUTOPILOT_VERSION says SET_ATTITUDE_TARGET is not taken
    assert not accepted[("px4", (1, 13, 3), 0, False, "attitude")]
    assert accepted[("px4", None, None, False, "rates")] and accepted[("ardupilot", (4, 5, 0), 0, True, "rates")]


def test_thrust_setup_params_are_the_profiles_for_hover_scaled_outputs_only():
    ap, px4 = autopilots.by_name("ardupilot"), autopilots.by_name("px4")
    assert outputs.thrust_setup_params("attitude", ap) == (("GUID_OPTIONS", 8.0),)     # bit 3: thrust is thrust
    assert outputs.thrust_setup_params("rates", ap) == outputs.thrust_setup_params("attitude", ap)
    assert outputs.thrust_setup_params("actuator", ap) == ()                          # actuator: no thrust target
    assert outputs.thrust_setup_params("attitude", px4) == ()
    with pytest.raises(ValueError, match="'torque'"):
        outputs.thrust_setup_params("torque", px4)
