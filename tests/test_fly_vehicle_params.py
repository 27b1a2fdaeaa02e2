"""Parameters a vehicle reports that quadlink's inner-loop model reads (quadlink/offboard/inner.py) and its
parameter client (quadlink/offboard/params.py): finite but edge values a real ArduPilot may have, and non-finite
values no autopilot reports (a spoofer with the vehicle's ids, a broken vehicle). Each gives a flight or a one-line
refusal, never "internal error in phase configure" (before: ValueError: tau_att_s must be in (0, 2] s)."""
from __future__ import annotations

import math

import pytest

from faultkit import procs, start_pair  # noqa: F401 (fixture)
from quadlink.core.params import load_airframe
from quadlink.link import mavlink as ml
from quadlink.offboard.inner import TAU_MAX_S, TAU_MIN_S, response_from_params
from quadlink.offboard.params import ParamClient

NAN, INF = float("nan"), float("inf")


@pytest.mark.process
@pytest.mark.parametrize("param", ["ATC_INPUT_TC=0", "ATC_ACCEL_R_MAX=0"])
def test_ardupilot_with_edge_inner_parameters_flies(tmp_path, procs, param):
    # ATC_INPUT_TC 0 (no input shaping) and ATC_ACCEL_R_MAX 0 (no acceleration limit) are within ArduPilot's own
    # ranges (0..1 s, 0..180000 cdeg/s^2). Before: ATC_INPUT_TC=0 -> tau_att_s 0 -> internal error, exit 1
    fly, veh, gcs = start_pair(tmp_path, procs, veh_args=["--autopilot", "ardupilot", "--lockstep",
                                                          "--param", "GUID_OPTIONS=8", "--param", param],
                               fly_args=["--target", 0, 0, 1, "--hold", 1], gcs=False)
    rc = fly.wait(90.0)
    text = fly.text()
    assert rc == 0 and "disarm -> done" in text and "internal error" not in text, text[-3000:]


@pytest.mark.parametrize("model,values", [
    ("px4", {"MC_ROLL_P": NAN}), ("px4", {"MC_ROLL_P": INF}), ("px4", {"MC_YAW_P": -1e30}),
    ("px4", {"MC_ROLLRATE_K": NAN, "MC_ROLLRATE_P": 1e30}),
    ("ardupilot", {"ATC_INPUT_TC": 1e30}), ("ardupilot", {"ATC_INPUT_TC": -1.0}), ("ardupilot", {"ATC_INPUT_TC": 0.0}),
    ("ardupilot", {"ATC_ACCEL_R_MAX": 1e-30}), ("ardupilot", {"ATC_ACCEL_R_MAX": -5.0}),
    ("twin", {"SMC_ATT_WN": -3.0}), ("twin", {"SMC_ATT_WN": 1e-30}), ("twin", {"SMC_ATT_WN": NAN}),
    ("px4", {"RPY_KP_ATT": 1e30, "RPY_KD_ATT": 1e-30}), ("px4", {"RPY_KP_ATT": 5.0, "RPY_KD_ATT": 1.0, "RPY_K_W": NAN}),
])
def test_any_reported_inner_parameter_gives_a_bounded_model(model, values):
    r = response_from_params(model, values, load_airframe())
    for v in (r.tau_att_s, r.tau_yaw_s, r.tau_rate_s, r.tau_thrust_s):
        assert TAU_MIN_S <= v <= TAU_MAX_S
    assert 0.0 <= r.extra_large_s <= TAU_MAX_S
    for name, v in values.items():                       # a non-finite value is never "from the vehicle"
        if not math.isfinite(v):
            assert r.sources.get(name) != "vehicle", r.sources


def test_defaults_unchanged_by_the_bounds():
    af = load_airframe()
    px4, ap = response_from_params("px4", {}, af), response_from_params("ardupilot", {}, af)
    assert (round(px4.tau_att_s, 4), round(px4.tau_yaw_s, 4)) == (0.1538, 0.3571)
    assert (ap.tau_att_s, round(ap.tau_yaw_s, 4)) == (0.15, 0.2056)


class _Conn:
    def __init__(self):
        self.mav = ml.MAVLink(None, 245, 191)
        self.sent = []

    def send(self, m):
        self.sent.append(m)


def test_param_client_refuses_a_non_finite_value_and_keeps_waiting():
    mav = ml.MAVLink(None, 1, 1)
    pc = ParamClient(_Conn(), 1, bytewise=False)
    r = pc.read("GUID_OPTIONS", 0.0)
    for v in (NAN, INF):
        m = mav.param_value_encode(b"GUID_OPTIONS", v, ml.MAV_PARAM_TYPE_REAL32, 100, 5)
        m.pack(mav)
        pc.handle(m, 0.1)
    assert not r.done and "GUID_OPTIONS" not in pc.values and pc.refused == 2
    m = mav.param_value_encode(b"GUID_OPTIONS", 8.0, ml.MAV_PARAM_TYPE_REAL32, 100, 5)
    m.pack(mav)
    pc.handle(m, 0.2)
    assert r.done and pc.values["GUID_OPTIONS"] == 8.0
