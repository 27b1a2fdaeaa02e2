"""Mission protocol client: download (and upload) a vehicle's mission, fence or rally list.

    items = download(conn, target_system=1)               # -> [MissionItem], MISSION_ITEM_INT fields
    upload(conn, items, target_system=1)                  # for tests, scripts and the Python API

The client side of the exchange sim_vehicle/missions.py serves (mavlink.io "Mission Protocol"): each request is
retried `retries` times after `timeout_s` without an answer, as QGroundControl and MAVSDK do; a MISSION_ACK with a
result other than ACCEPTED ends the transfer with a MissionError naming the result. Blocking: used before the
flight's event loop starts (`quadlink fly --mission vehicle`) and by the API, not on the control path.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

from quadlink.link import mavlink as ml
from quadlink.paths.waypoints import MissionItem

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class UploadItem:
    """One item to upload: MISSION_ITEM_INT's content (x, y in degE7 for global frames, else metres x 1e4)."""
    command: int
    x: int
    y: int
    z: float
    frame: int = ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = float("nan")


class MissionError(RuntimeError):
    """A mission transfer that failed; one line naming the step and the vehicle's result."""


def _result_name(code: int) -> str:
    e = ml.enums["MAV_MISSION_RESULT"].get(code)
    return e.name if e is not None else str(code)


def _from_vehicle(m, ts, tc):
    return m.get_srcSystem() == ts and m.get_srcComponent() == tc


def _exchange(conn, send, types, ts, tc, timeout_s, retries, what, accept=None):
    """Send, then wait for a message of `types` from the target; resend on timeout. Returns the message."""
    for attempt in range(retries + 1):
        send()
        m = conn.wait_message(types | {"MISSION_ACK"}, timeout_s,
                              lambda m: _from_vehicle(m, ts, tc) and (accept is None or m.get_type() == "MISSION_ACK"
                                                                      or accept(m)))
        if m is None:
            log.debug("mission: no answer to %s (attempt %d)", what, attempt + 1)
            continue
        if m.get_type() == "MISSION_ACK" and "MISSION_ACK" not in types:
            raise MissionError(f"mission {what}: vehicle answered {_result_name(m.type)}")
        return m
    raise MissionError(f"mission {what}: no answer from system {ts} after {retries + 1} tries of {timeout_s:g} s")


def download(conn, target_system: int, target_component: int = 1, mission_type: int = 0, *,
             timeout_s: float = 0.5, retries: int = 4) -> list[MissionItem]:
    ts, tc = target_system, target_component
    cnt = _exchange(conn, lambda: conn.send(ml.MAVLink_mission_request_list_message(ts, tc, mission_type)),
                    {"MISSION_COUNT"}, ts, tc, timeout_s, retries, "request list",
                    accept=lambda m: getattr(m, "mission_type", 0) == mission_type)
    items: list[MissionItem] = []
    for seq in range(cnt.count):
        it = _exchange(conn, lambda s=seq: conn.send(ml.MAVLink_mission_request_int_message(ts, tc, s, mission_type)),
                       {"MISSION_ITEM_INT"}, ts, tc, timeout_s, retries, f"item {seq}",
                       accept=lambda m, s=seq: m.seq == s)
        items.append(MissionItem(it.seq, it.frame, it.command, it.param1, it.param4, float(it.x), float(it.y), it.z))
    conn.send(ml.MAVLink_mission_ack_message(ts, tc, ml.MAV_MISSION_ACCEPTED, mission_type))
    log.info("mission: downloaded %d items (type %d) from system %d", len(items), mission_type, ts)
    return items


def upload(conn, items: list[UploadItem], target_system: int, target_component: int = 1, mission_type: int = 0, *,
           timeout_s: float = 0.5, retries: int = 4) -> None:
    """Upload MISSION_ITEM_INT messages (seq, target fields are set here) and wait for the final ACK."""
    ts, tc = target_system, target_component
    n = len(items)

    def make(seq):
        m = items[seq]
        return ml.MAVLink_mission_item_int_message(ts, tc, seq, m.frame, m.command, 0, 1, m.param1, m.param2,
                                                   m.param3, m.param4, m.x, m.y, m.z, mission_type)

    if n == 0:
        ack = _exchange(conn, lambda: conn.send(ml.MAVLink_mission_count_message(ts, tc, 0, mission_type)),
                        {"MISSION_ACK"}, ts, tc, timeout_s, retries, "count 0")
        if ack.type != ml.MAV_MISSION_ACCEPTED:
            raise MissionError(f"mission clear: vehicle answered {_result_name(ack.type)}")
        return
    req_types = {"MISSION_REQUEST_INT", "MISSION_REQUEST"}
    m = _exchange(conn, lambda: conn.send(ml.MAVLink_mission_count_message(ts, tc, n, mission_type)),
                  req_types, ts, tc, timeout_s, retries, "count")
    sent = set()
    while True:
        if m.get_type() == "MISSION_ACK":
            if m.type != ml.MAV_MISSION_ACCEPTED:
                raise MissionError(f"mission upload: vehicle answered {_result_name(m.type)}")
            if len(sent) < n:
                raise MissionError(f"mission upload: vehicle accepted after {len(sent)} of {n} items")
            log.info("mission: uploaded %d items (type %d) to system %d", n, mission_type, ts)
            return
        seq = m.seq
        if not 0 <= seq < n:
            raise MissionError(f"mission upload: vehicle asked for item {seq} of {n}")
        sent.add(seq)
        m = _exchange(conn, lambda s=seq: conn.send(make(s)), req_types | {"MISSION_ACK"}, ts, tc, timeout_s,
                      retries, f"item {seq}")
