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
one ArduPilot group (sim_vehicle/services.py).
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
