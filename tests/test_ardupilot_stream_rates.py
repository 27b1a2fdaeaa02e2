"""sim_vehicle's ArduPilot personality answers REQUEST_DATA_STREAM as ArduPilot does, over real UDP (the in-process
vehicle harness, vehicle time driven by the test).

ArduPilot (GCS_Param.cpp handle_request_data_stream, GCS_Common.cpp get_interval_for_stream and
set_ap_message_interval): the rate goes into an int16 SRn_* parameter, the interval is 1000 / rate whole ms, capped
at 60000 ms, raised to 80 % of the main loop's period (3 ms at ArduCopter's 400 Hz: at most 333 messages a second);
a rate above 1000 Hz is a 0 ms interval, which stops the group; start_stop other than 0 / 1 is ignored. Before, the
sim took any uint16 rate at face value down to a 1 ms interval: 65,535 Hz asked gave 1,000 ATTITUDE a second.
"""
import pytest

from quadlink.link import mavlink as ml
from sim_vehicle.streams import ardupilot_stream_interval_us
from vehicle_harness import Harness

EXTRA1 = ml.MAV_DATA_STREAM_EXTRA1          # ATTITUDE (and ATTITUDE_QUATERNION) in the sim's ArduPilot groups


@pytest.fixture
def ap_1khz():
    h = Harness("ardupilot", rate_hz=1000.0)     # a 1 ms vehicle tick, so a 3 ms interval can show
    yield h
    h.close()


def _attitude_per_s(h, rate_hz, start_stop=1, seconds=2.0) -> float:
    h.send(h.c.mav.request_data_stream_encode(1, 1, EXTRA1, rate_hz, start_stop))
    h.run(0.1)
    h.take("ATTITUDE")
    h.run(seconds)
    return len(h.take("ATTITUDE")) / seconds


def test_rates_ardupilot_grants(ap_1khz):
    assert _attitude_per_s(ap_1khz, 50) == pytest.approx(50, abs=1)
    assert _attitude_per_s(ap_1khz, 3) == pytest.approx(1000 / 333, abs=0.6)     # 333 ms: whole milliseconds
    # 500 Hz asked: 2 ms, below 80 % of the 2.5 ms loop period -> 3 ms (was 500 a second)
    assert _attitude_per_s(ap_1khz, 500) == pytest.approx(1000 / 3, abs=4)


def test_rate_over_1000_hz_stops_the_group(ap_1khz):
    assert _attitude_per_s(ap_1khz, 50) > 40
    assert _attitude_per_s(ap_1khz, 2000) == 0          # 1000 / 2000 = 0 ms: set_ap_message_interval removes it


def test_rate_that_wraps_int16_is_once_a_minute(ap_1khz):
    # 65535 is -1 in ArduPilot's int16 SRn_ parameter: 1000 / -1 as an unsigned interval, capped at 60 s
    assert _attitude_per_s(ap_1khz, 65535, seconds=3.0) <= 1 / 3.0


def test_start_stop_other_than_0_or_1_is_ignored(ap_1khz):
    assert _attitude_per_s(ap_1khz, 50) == pytest.approx(50, abs=1)
    assert _attitude_per_s(ap_1khz, 5, start_stop=2) == pytest.approx(50, abs=1)     # unchanged
    assert _attitude_per_s(ap_1khz, 5, start_stop=0) == 0


def test_interval_arithmetic_matches_ardupilots_c():
    us = ardupilot_stream_interval_us
    assert us(1, 1) == 1_000_000 and us(1, 7) == 142_000 and us(1, 400) == 3_000 and us(1, 1000) == 3_000
    assert us(1, 1001) == -1 and us(1, 0) == -1 and us(0, 50) == -1 and us(3, 50) is None
    # int16 wrap: 65535 is -1, 64536 is -1000 (1000 / that < 0: 60 s); 32768 is -32768 (1000 / that = 0: off)
    assert us(1, 65535) == 60_000_000 and us(1, 64536) == 60_000_000 and us(1, 32768) == -1 and us(1, 32767) == -1
    assert us(1, 100, loop_rate_hz=50) == 25_000          # 20 ms Plane-like loop: 80 % of it is 25 ms
