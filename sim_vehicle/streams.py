"""Per-link telemetry streams: each personality's default rates, as the real autopilot sets them, and what is due.

PX4 (src/modules/mavlink/mavlink_main.cpp, Mavlink::configure_streams_to_default): PX4 SITL starts its offboard
API link (udp 14540) in MAVLINK_MODE_ONBOARD and its GCS link (udp 14550) in MAVLINK_MODE_NORMAL. Here the first
--out link is the onboard link and every further one a normal link. "unlimited" (GPS_RAW_INT on ONBOARD: every
new GPS sample) is the simulated GPS rate, 10 Hz. Streams the mode does not list are off.
ArduPilot (libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp): every SRn_* stream group defaults to 1 Hz on every
link until a ground station asks for more (REQUEST_DATA_STREAM per group, or SET_MESSAGE_INTERVAL); the groups
are AP_STREAMS below.
Rates are per link and in vehicle (simulated) time; MAV_CMD_SET_MESSAGE_INTERVAL changes one message (interval
semantics, MAVLink common.xml: -1 off, 0 back to this table's default, > 0 interval in us), REQUEST_DATA_STREAM
one ArduPilot group (sim_vehicle/services.py) with ArduPilot's own arithmetic (ardupilot_stream_interval_us).
"""
from __future__ import annotations

from quadlink.autopilots import ardupilot as _ap
from quadlink.autopilots import px4 as _px4

STREAMABLE = ("HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION", "ATTITUDE_TARGET", "LOCAL_POSITION_NED",
              "GLOBAL_POSITION_INT", "ODOMETRY", "HIGHRES_IMU", "SYS_STATUS", "EXTENDED_SYS_STATE", "HOME_POSITION", "GPS_RAW_INT",
              "BATTERY_STATUS", "VFR_HUD", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS")
# The default rates are the autopilots' own facts and live in their profiles (quadlink/autopilots: px4.py
# ONBOARD_HZ / NORMAL_HZ, ardupilot.py STREAM_GROUPS / DEFAULT_HZ); the names below are kept for importers.
GPS_HZ = _px4.GPS_HZ
PX4_ONBOARD_HZ, PX4_NORMAL_HZ = _px4.ONBOARD_HZ, _px4.NORMAL_HZ
AP_STREAMS = _ap.STREAM_GROUPS               # ArduPilot REQUEST_DATA_STREAM groups (which SRn_* streams what)
AP_SR_DEFAULT_HZ = _ap.SR_DEFAULT_HZ
ARDUPILOT_HZ = _ap.DEFAULT_HZ

# ArduPilot's REQUEST_DATA_STREAM (libraries/GCS_MAVLink: GCS_Param.cpp handle_request_data_stream, GCS_Common.cpp
# get_interval_for_stream and set_ap_message_interval / cap_message_interval):
#   start_stop 0: rate 0 (stop); 1: rate = req_message_rate stored in the int16 SRn_* parameter; anything else: ignored;
#   rate 0: the group is off; interval = 1000 / rate ms in C integer arithmetic (truncated toward zero), so a rate
#   above 1000 Hz is 0 ms (off), and one that wrapped to -1..-1000 (65535..64536 asked) is negative, a huge uint32_t,
#   capped at 60000 ms (once a minute; -1001..-32768 truncate to 0: off); an interval shorter
#   than 80 % of the main loop's period is raised to it (loop period / 800, in ms, truncated: 3 ms at ArduCopter's
#   SCHED_LOOP_RATE 400 Hz, so at most 333 messages a second of each).
AP_SCHED_LOOP_RATE_HZ = 400          # ArduCopter SCHED_LOOP_RATE default
AP_MAX_STREAM_INTERVAL_MS = 60_000


def ardupilot_stream_interval_us(start_stop: int, req_message_rate: int,
                                 loop_rate_hz: int = AP_SCHED_LOOP_RATE_HZ) -> int | None:
    """The interval [us, vehicle time] ArduPilot gives each message of a group after a REQUEST_DATA_STREAM:
    -1 = off, None = the request is ignored (start_stop neither 0 nor 1)."""
    if start_stop == 0:
        rate = 0
    elif start_stop == 1:
        rate = (int(req_message_rate) & 0xFFFF) - (0x10000 if int(req_message_rate) & 0x8000 else 0)   # int16_t
    else:
        return None
    if rate == 0:
        return -1
    ms = int(1000 / rate)                       # C division truncates toward zero
    if ms < 0 or ms > AP_MAX_STREAM_INTERVAL_MS:  # a negative int in a uint32_t: "> 60000"
        ms = AP_MAX_STREAM_INTERVAL_MS
    if ms == 0:
        return -1                               # set_ap_message_interval(id, 0): removed from its bucket
    loop_us = 1_000_000 // loop_rate_hz
    if ms * 800 < loop_us:
        ms = int(loop_us / 800.0)
    return ms * 1000


def default_rates(personality, link_index: int) -> dict:
    """{message: Hz} a link starts with (missing = off): the personality's own (profile.default_stream_hz)."""
    return personality.default_stream_hz(link_index)


class Streams:
    """Per-link message intervals in simulated microseconds, and what is due."""

    def __init__(self, defaults_hz: dict | None = None):
        self.defaults_hz = dict(PX4_ONBOARD_HZ if defaults_hz is None else defaults_hz)
        self.interval_us = {n: self._default_us(n) for n in STREAMABLE}
        self.next_us = {n: 0 for n in STREAMABLE}
        self._quiet_until: dict = {}       # skip tuple -> no stream due before this time (due(); reset on change)

    def _default_us(self, name: str) -> int:
        hz = self.defaults_hz.get(name, 0.0)
        return int(round(1e6 / hz)) if hz > 0.0 else -1

    def set_interval(self, name: str, interval_us: int, now_us: int) -> None:
        """interval_us: -1 off, 0 default, > 0 interval."""
        if interval_us == 0:
            interval_us = self._default_us(name)
        self.interval_us[name] = interval_us
        self.next_us[name] = now_us
        self._quiet_until.clear()

    def get_interval(self, name: str) -> int:
        return self.interval_us.get(name, -1)

    def due(self, now_us: int, skip=()):
        quiet = self._quiet_until
        key = skip if type(skip) is tuple else tuple(skip)
        if now_us < quiet.get(key, -1):
            return []                      # nothing due before then (most lockstep steps)
        out = []
        nxt = self.next_us
        first = None                       # the earliest next time among the streams not skipped
        for name, iv in self.interval_us.items():
            if iv <= 0 or name in skip:
                continue
            t = nxt.get(name, 0)
            if now_us >= t:
                out.append(name)
                n = t + iv
                nxt[name] = t = n if n > now_us else now_us + iv
            if first is None or t < first:
                first = t
        if len(quiet) > 8:
            quiet.clear()
        quiet[key] = now_us + 1 if first is None else first
        return out
