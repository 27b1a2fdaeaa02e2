"""PARAM_SET as the autopilots convert it, over real UDP (the in-process vehicle harness), and what a parameter says
it does.

ArduPilot (AP_Param::set_float, reached from GCS_Param.cpp handle_param_set): the float it is sent, plus 0.01 away
from zero, is cast to the parameter's integer type -- a truncation: GUID_OPTIONS 8.6 is 8, ATC_RATE_FF_ENAB -0.6 is
0. The sim rounded (9; -1, then refused as out of range). PX4 sends INT32 as its bit pattern (exact, unchanged).
Out-of-range values stay refused, stricter than both autopilots on purpose (sim_vehicle/params.py, set_from_wire).
"""
import struct

import pytest

from quadlink.link import mavlink as ml
from sim_vehicle.inner.motors import plant_motor_tau_s
from sim_vehicle.params import ALL_PARAMS
from vehicle_harness import ap, px4  # noqa: F401 (fixtures)


def _set(h, name: str, value: float, ptype=ml.MAV_PARAM_TYPE_REAL32) -> float:
    h.take("PARAM_VALUE")
    h.send(h.c.mav.param_set_encode(1, 1, name.encode(), value, ptype))
    echo = [m for m in h.take("PARAM_VALUE") if m.param_id == name]
    assert echo, f"no PARAM_VALUE for {name}"
    return echo[-1].param_value


@pytest.mark.parametrize("name,sent,stored", [
    ("GUID_OPTIONS", 8.6, 8),            # 8.61 cast to int: 8 (round() gave 9)
    ("GUID_OPTIONS", 8.995, 9),          # 9.005 -> 9: the 0.01 is there so a float just under keeps its integer
    ("ATC_RATE_FF_ENAB", -0.6, 0),       # -0.61 -> 0 (round() gave -1: refused as out of range, echo stayed 1)
    ("MOT_YAW_HEADROOM", 199.4, 199),
])
def test_ardupilot_integer_parameters_truncate_as_ap_param(ap, name, sent, stored):  # noqa: F811
    assert _set(ap, name, sent) == stored            # ArduPilot's PARAM_VALUE: a C cast of the integer
    key = ap.v.params.by_name[name].key
    assert ap.v.params[key] == stored


def test_px4_integer_parameters_are_their_bits(px4):  # noqa: F811
    bits = struct.unpack("<f", struct.pack("<i", 4))[0]
    echo = _set(px4, "COM_OBL_RC_ACT", bits, ml.MAV_PARAM_TYPE_INT32)
    assert struct.unpack("<i", struct.pack("<f", echo))[0] == 4 and px4.v.params["obl_act"] == 4


def test_out_of_range_stays_refused_on_both(px4, ap):  # noqa: F811
    assert _set(px4, "COM_OF_LOSS_T", 100.0) == pytest.approx(1.0)        # PX4 itself would store 100
    assert _set(ap, "GUID_TIMEOUT", 10.0) == pytest.approx(3.0)           # ArduPilot itself would store 10
    assert any("out of range" in t.text for t in px4.take("STATUSTEXT") + ap.take("STATUSTEXT"))


def test_sim_mot_tc_says_it_is_the_one_motor_lag_unless_the_airframe_gives_one():
    doc = next(p for p in ALL_PARAMS if p.px4 == "SIM_MOT_TC").doc
    assert "SIM_MOT_TAU" in doc and "inner loops only" not in doc
    # what it says (sim_vehicle.inner.motors, 910ac06): the airframe's motor_tau_s when > 0, else SIM_MOT_TC
    assert plant_motor_tau_s(0.05, 0.02) == 0.05 and plant_motor_tau_s(0.0, 0.02) == 0.02
