"""Microservices other than commands and missions: parameters, TIMESYNC, REQUEST_DATA_STREAM.

- Parameters (ML-DOC parameter.md, reference §4.2): PARAM_REQUEST_LIST -> every parameter as PARAM_VALUE with
  param_count/param_index (a repeat from the same requester and link within 1 s of vehicle time: ignored, counted); PARAM_REQUEST_READ by name or index; PARAM_SET -> apply, echo PARAM_VALUE on every
  link (refused: echo the unchanged value + STATUSTEXT, counted, one log line a second). INT32 values use the
  personality's encoding; PX4 refuses a param_type that is not the parameter's own (params.ParamTypeError).
- Mission, fence and rally storage: sim_vehicle/missions.py (the mission protocol).
- TIMESYNC (ML-DOC timesync.md): a request (tc1 = 0) is answered with tc1 = our simulated time [ns], ts1 echoed.
- REQUEST_DATA_STREAM (ArduPilot only, AP-REQ): sets the interval of every message of the stream group on
  the link it came from, as ArduPilot computes it (sim_vehicle.streams.ardupilot_stream_interval_us: an int16 rate,
  1000 / rate whole ms, at most 333 Hz, a rate over 1000 Hz stops the group, 64536..65535 are once a minute);
  rate 0 or start_stop 0 stops the group, any other start_stop is ignored.
"""
from __future__ import annotations

from quadlink.link import mavlink as ml

from sim_vehicle.params import ParamError
from sim_vehicle.streams import ardupilot_stream_interval_us
from sim_vehicle.telemetry import AP_STREAMS


LIST_REPEAT_US = 1_000_000     # a PARAM_REQUEST_LIST from the same requester and link within 1 s is not resent


class Services:
    def __init__(self, vehicle):
        self.v = vehicle
        self._list_sent_us: dict = {}      # (link, sysid, compid) -> vehicle time of the last full list

    # ------------------------------------------------------------------ parameters
    def _value_msg(self, p):
        t = self.v.params
        value, ptype = t.wire(p)
        name = t.name(p)
        return ml.MAVLink_param_value_message(name.encode(), value, ptype, len(t.defs), t.index[name])

    def param_request_list(self, link, m):
        v = self.v
        if not v.addressed_to_me(m, "param"):
            return
        # one request -> the whole table (~80 PARAM_VALUE): a flood of requests was a x80 amplifier (1,808
        # requests in 1.5 s -> 138,206 replies); PX4 restarts its one list instead of sending another
        key = (id(link), m.get_srcSystem(), m.get_srcComponent())
        last = self._list_sent_us.get(key)
        if last is not None and 0 <= v.t_us - last < LIST_REPEAT_US:
            v.count_ignored("PARAM_REQUEST_LIST repeated within 1 s (the list is being sent)")
            return
        if len(self._list_sent_us) > 256:     # bounded: senders come and go
            self._list_sent_us.clear()
        self._list_sent_us[key] = v.t_us
        for p in v.params.defs:
            link.send(self._value_msg(p))

    def param_request_read(self, link, m):
        if not self.v.addressed_to_me(m, "param"):
            return
        t = self.v.params
        if m.param_index >= 0:
            if m.param_index >= len(t.defs):
                self.v.count_ignored(f"PARAM_REQUEST_READ index {m.param_index} out of range")
                return
            p = t.defs[m.param_index]
        else:
            p = t.by_name.get(_name(m.param_id))
            if p is None:
                self.v.count_ignored(f"PARAM_REQUEST_READ unknown {_name(m.param_id)!r}")
                return
        link.send(self._value_msg(p))

    def param_set(self, link, m):
        v = self.v
        if not v.addressed_to_me(m, "param"):
            return
        name = _name(m.param_id)
        t = v.params
        try:
            p = t.set_from_wire(name, m.param_value, m.param_type)
            v.log(f"param {name} set")
        except ParamError as e:
            v.params_refused += 1
            v.statustext(4, f"Param not set: {e}"[:50], refusal=True)
            v.log(f"PARAM_SET refused: {e} [total {v.params_refused}]", key="prm:" + type(e).__name__)
            p = t.by_name.get(name)
            if p is None:
                return
        msg = self._value_msg(p)
        for ln in v.links:
            ln.send(msg)

    # ------------------------------------------------------------------ timesync / streams
    def timesync(self, link, m):
        if m.tc1 == 0:
            link.send(ml.MAVLink_timesync_message(self.v.t_us * 1000, m.ts1))

    def request_data_stream(self, link, m):
        v = self.v
        if not v.pers.request_data_stream:
            v.count_ignored(f"REQUEST_DATA_STREAM ({v.pers.label} does not implement it)")
            return
        if not v.addressed_to_me(m, "stream"):
            return
        interval_us = ardupilot_stream_interval_us(m.start_stop, m.req_message_rate)
        if interval_us is None:
            v.count_ignored(f"REQUEST_DATA_STREAM start_stop {m.start_stop} (neither 0 nor 1)")
            return
        groups = list(AP_STREAMS) if m.req_stream_id == ml.MAV_DATA_STREAM_ALL else [m.req_stream_id]
        streams = v.streams_for(link)
        for g in groups:
            for name in AP_STREAMS.get(g, ()):
                streams.set_interval(name, interval_us, v.t_us)


def _name(pid) -> str:
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return pid.rstrip("\x00")
