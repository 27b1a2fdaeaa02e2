"""The MAVLink mission protocol (mavlink.io "Mission Protocol"): upload, download and clear of the mission,
the geofence and the rally points, stored per mission_type as PX4 and ArduPilot do, so a ground station can
plan on sim_vehicle and `quadlink fly --mission vehicle` can download what it planned.

Upload (GCS -> vehicle):   MISSION_COUNT(n) -> MISSION_REQUEST_INT(0) -> MISSION_ITEM_INT(0) -> ... -> MISSION_ACK
Download (vehicle -> GCS): MISSION_REQUEST_LIST -> MISSION_COUNT(n) -> MISSION_REQUEST_INT(i) -> MISSION_ITEM_INT(i)
                           ... -> MISSION_ACK (from the GCS)
Clear:                     MISSION_CLEAR_ALL(type; 255 = all) -> MISSION_ACK(ACCEPTED)

Rules kept from the autopilots:
- An upload is one transaction with one peer: the new list replaces the old only when the last item arrived;
  an item out of sequence is answered by requesting the expected one again; a transaction idle for
  UPLOAD_TIMEOUT_S of vehicle time is dropped (the stored list is unchanged); a second peer starting an upload
  meanwhile gets MISSION_ACK(DENIED).
- Items are validated: the command must belong to the mission_type (fence items only in the fence, rally points
  only in the rally list), coordinates finite, global frames' latitude/longitude in range; the first bad item ends
  the upload with the matching MAV_MISSION_* result and leaves the stored list unchanged.
- Capacity MAX_ITEMS per type (MAV_MISSION_NO_SPACE beyond).
- ArduPilot keeps the home position as mission item 0: a download starts with it and the item 0 of an upload is
  overwritten by home (personality flag mission_home_at_seq0). PX4 has no such item.
- MISSION_REQUEST / MISSION_ITEM (the deprecated float versions) are answered in kind.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadlink.link import mavlink as ml

UPLOAD_TIMEOUT_S = 5.0
INT32_MAX = 2**31 - 1
MAX_ITEMS = 500
TYPES = {ml.MAV_MISSION_TYPE_MISSION: "mission", ml.MAV_MISSION_TYPE_FENCE: "fence",
         ml.MAV_MISSION_TYPE_RALLY: "rally"}
FENCE_CMDS = {ml.MAV_CMD_NAV_FENCE_RETURN_POINT, ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
              ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, ml.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
              ml.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
RALLY_CMDS = {ml.MAV_CMD_NAV_RALLY_POINT}
GLOBAL_FRAMES = {ml.MAV_FRAME_GLOBAL, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, ml.MAV_FRAME_GLOBAL_INT,
                 ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, ml.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                 ml.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
KNOWN_FRAMES = GLOBAL_FRAMES | {ml.MAV_FRAME_MISSION, ml.MAV_FRAME_LOCAL_NED, ml.MAV_FRAME_LOCAL_ENU}


@dataclass(frozen=True, slots=True)
class Item:
    """One stored item, as MISSION_ITEM_INT carries it (x, y in degE7 for global frames)."""
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


@dataclass
class _Upload:
    peer: tuple[int, int]
    mission_type: int
    count: int
    items: list
    last_s: float


class MissionServer:
    def __init__(self, vehicle):
        self.v = vehicle
        self.lists: dict[int, list[Item]] = {t: [] for t in TYPES}
        self.upload: _Upload | None = None
        self.uploads_done = 0

    # ------------------------------------------------------------------ helpers
    def _now_s(self) -> float:
        return self.v.t_us * 1e-6

    def _ack(self, link, m, result, mission_type):
        link.send(ml.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(), result, mission_type))

    def _type(self, link, m):
        mt = getattr(m, "mission_type", 0)
        if mt not in TYPES:
            self.v.count_ignored(f"{m.get_type()} for mission_type {mt}")
            self._ack(link, m, ml.MAV_MISSION_UNSUPPORTED, mt)
            return None
        return mt

    def _home_item(self) -> Item:
        lat, lon, alt = self.v.home
        return Item(ml.MAV_FRAME_GLOBAL, ml.MAV_CMD_NAV_WAYPOINT, 0, 1, (0.0, 0.0, 0.0, 0.0),
                    int(round(lat * 1e7)), int(round(lon * 1e7)), float(alt))

    def _stored(self, mt) -> list[Item]:
        items = self.lists[mt]
        if mt == ml.MAV_MISSION_TYPE_MISSION and getattr(self.v.pers, "mission_home_at_seq0", False):
            return [self._home_item()] + items[1:] if items else [self._home_item()]
        return items

    def _expire(self):
        up = self.upload
        if up is not None and self._now_s() - up.last_s > UPLOAD_TIMEOUT_S:
            self.v.log(f"mission upload ({TYPES[up.mission_type]}) from {up.peer} timed out at item "
                       f"{len(up.items)}/{up.count}; stored list unchanged")
            self.upload = None

    def _request(self, link, peer, seq, mt, as_int=True):
        cls = ml.MAVLink_mission_request_int_message if as_int else ml.MAVLink_mission_request_message
        link.send(cls(peer[0], peer[1], seq, mt))

    # ------------------------------------------------------------------ download
    def mission_request_list(self, link, m):
        if not self.v.addressed_to_me(m, "mission"):
            return
        mt = self._type(link, m)
        if mt is None:
            return
        link.send(ml.MAVLink_mission_count_message(m.get_srcSystem(), m.get_srcComponent(),
                                                   len(self._stored(mt)), mt))

    def mission_request(self, link, m):
        if not self.v.addressed_to_me(m, "mission"):
            return
        mt = self._type(link, m)
        if mt is None:
            return
        if self.upload is not None and self.upload.peer == (m.get_srcSystem(), m.get_srcComponent()):
            return                                 # a request from the peer we are uploading from: not a download
        items = self._stored(mt)
        if not 0 <= m.seq < len(items):
            self._ack(link, m, ml.MAV_MISSION_INVALID_SEQUENCE, mt)
            return
        it = items[m.seq]
        cur = 1 if m.seq == 0 and mt == ml.MAV_MISSION_TYPE_MISSION else 0
        if m.get_type() == "MISSION_REQUEST_INT":
            link.send(ml.MAVLink_mission_item_int_message(
                m.get_srcSystem(), m.get_srcComponent(), m.seq, it.frame, it.command, cur, it.autocontinue,
                *it.params, it.x, it.y, it.z, mt))
        else:                                      # float item: degrees for global frames
            scale = 1e-7 if it.frame in GLOBAL_FRAMES else 1e-4
            link.send(ml.MAVLink_mission_item_message(
                m.get_srcSystem(), m.get_srcComponent(), m.seq, _float_frame(it.frame), it.command, cur,
                it.autocontinue, *it.params, it.x * scale, it.y * scale, it.z, mt))

    def mission_ack(self, link, m):
        pass                                       # the end of a download: nothing to keep

    # ------------------------------------------------------------------ upload
    def mission_count(self, link, m):
        if not self.v.addressed_to_me(m, "mission"):
            return
        mt = self._type(link, m)
        if mt is None:
            return
        self._expire()
        peer = (m.get_srcSystem(), m.get_srcComponent())
        if self.upload is not None and self.upload.peer != peer:
            self._ack(link, m, ml.MAV_MISSION_DENIED, mt)
            self.v.statustext(4, "Mission upload busy with another peer", refusal=True)
            return
        if m.count > MAX_ITEMS:
            self.upload = None
            self._ack(link, m, ml.MAV_MISSION_NO_SPACE, mt)
            self.v.statustext(4, f"Mission too long: {m.count} > {MAX_ITEMS} items"[:50], refusal=True)
            return
        if m.count == 0:
            self.upload = None
            self.lists[mt] = []
            self._ack(link, m, ml.MAV_MISSION_ACCEPTED, mt)
            return
        self.upload = _Upload(peer, mt, m.count, [], self._now_s())
        self._request(link, peer, 0, mt)

    def mission_item(self, link, m):
        if not self.v.addressed_to_me(m, "mission"):
            return
        mt = getattr(m, "mission_type", 0)
        self._expire()
        up = self.upload
        peer = (m.get_srcSystem(), m.get_srcComponent())
        if up is None or up.peer != peer or up.mission_type != mt:
            self.v.count_ignored(f"{m.get_type()} #{m.seq} outside an upload")
            self._ack(link, m, ml.MAV_MISSION_DENIED if up is not None else ml.MAV_MISSION_OPERATION_CANCELLED, mt)
            return
        as_int = m.get_type() == "MISSION_ITEM_INT"
        if m.seq != len(up.items):                 # lost or repeated item: ask again for the one we need
            self._request(link, peer, len(up.items), mt, as_int)
            return
        item, result = _validate(m, mt, as_int, MISSION_ALT_MAX_M.get(self.v.pers.name))
        if result != ml.MAV_MISSION_ACCEPTED:
            self.upload = None
            self._ack(link, m, result, mt)
            self.v.statustext(4, f"Mission item {m.seq} rejected", refusal=True)
            return
        up.items.append(item)
        up.last_s = self._now_s()
        if len(up.items) < up.count:
            self._request(link, peer, len(up.items), mt, as_int)
            return
        self.lists[mt] = up.items
        self.upload = None
        self.uploads_done += 1
        self.v.log(f"{TYPES[mt]} uploaded: {len(up.items)} items")
        self._ack(link, m, ml.MAV_MISSION_ACCEPTED, mt)

    def mission_clear_all(self, link, m):
        if not self.v.addressed_to_me(m, "mission"):
            return
        mt = getattr(m, "mission_type", 0)
        if mt == ml.MAV_MISSION_TYPE_ALL:
            for t in TYPES:
                self.lists[t] = []
        elif mt in TYPES:
            self.lists[mt] = []
        else:
            self._ack(link, m, ml.MAV_MISSION_UNSUPPORTED, mt)
            return
        self.upload = None
        self._ack(link, m, ml.MAV_MISSION_ACCEPTED, mt)


def _float_frame(frame: int) -> int:
    return {ml.MAV_FRAME_GLOBAL_INT: ml.MAV_FRAME_GLOBAL,
            ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: ml.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            ml.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: ml.MAV_FRAME_GLOBAL_TERRAIN_ALT}.get(frame, frame)


# ArduPilot's AP_Mission refuses an item with a location whose |z| >= LOCATION_ALT_MAX_M (83,000 m: the altitude in
# cm must fit its Location's int32) with MAV_MISSION_INVALID_PARAM7; PX4 stores the float (its feasibility check
# judges the mission when it is flown). Before: 1e30 m was stored on both personalities
MISSION_ALT_MAX_M = {"ardupilot": 83_000.0}


def _validate(m, mt, as_int, alt_max_m=None) -> tuple[Item | None, int]:
    """(item, MAV_MISSION_ACCEPTED) or (None, the MAV_MISSION_* result naming what is wrong)."""
    if m.frame not in KNOWN_FRAMES:
        return None, ml.MAV_MISSION_UNSUPPORTED_FRAME
    cmd = m.command
    if mt == ml.MAV_MISSION_TYPE_FENCE and cmd not in FENCE_CMDS:
        return None, ml.MAV_MISSION_UNSUPPORTED
    if mt == ml.MAV_MISSION_TYPE_RALLY and cmd not in RALLY_CMDS:
        return None, ml.MAV_MISSION_UNSUPPORTED
    if mt == ml.MAV_MISSION_TYPE_MISSION and cmd in FENCE_CMDS | RALLY_CMDS:
        return None, ml.MAV_MISSION_UNSUPPORTED
    params = (m.param1, m.param2, m.param3, m.param4)
    for k, v in enumerate(params):
        if math.isinf(v):                          # NaN means "unchanged/default" in many commands; inf never
            return None, ml.MAV_MISSION_INVALID_PARAM1 + k
    glob = m.frame in GLOBAL_FRAMES
    if as_int:
        x, y = int(m.x), int(m.y)
        lat, lon = x * 1e-7, y * 1e-7
    else:
        if not (math.isfinite(m.x) and math.isfinite(m.y)):
            return None, ml.MAV_MISSION_INVALID_PARAM5_X if not math.isfinite(m.x) else ml.MAV_MISSION_INVALID_PARAM6_Y
        lat, lon = m.x, m.y
        x, y = (int(round(m.x * 1e7)), int(round(m.y * 1e7))) if glob else (int(round(m.x * 1e4)), int(round(m.y * 1e4)))
        # stored as MISSION_ITEM_INT's int32 x/y (local frames: 1e-4 m): beyond +-214 km it cannot be sent back
        if not -INT32_MAX <= x <= INT32_MAX:
            return None, ml.MAV_MISSION_INVALID_PARAM5_X
        if not -INT32_MAX <= y <= INT32_MAX:
            return None, ml.MAV_MISSION_INVALID_PARAM6_Y
    if glob and not -90.0 <= lat <= 90.0:
        return None, ml.MAV_MISSION_INVALID_PARAM5_X
    if glob and not -180.0 <= lon <= 180.0:
        return None, ml.MAV_MISSION_INVALID_PARAM6_Y
    if not math.isfinite(m.z) or (alt_max_m is not None and m.frame != ml.MAV_FRAME_MISSION and abs(m.z) >= alt_max_m):
        return None, ml.MAV_MISSION_INVALID_PARAM7
    frame = m.frame if as_int or not glob else {ml.MAV_FRAME_GLOBAL: ml.MAV_FRAME_GLOBAL_INT,
                                                 ml.MAV_FRAME_GLOBAL_RELATIVE_ALT: ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                 ml.MAV_FRAME_GLOBAL_TERRAIN_ALT: ml.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
                                                 }.get(m.frame, m.frame)
    return Item(frame, cmd, 0, m.autocontinue, params, x, y, float(m.z)), ml.MAV_MISSION_ACCEPTED


__all__ = ["MAX_ITEMS", "UPLOAD_TIMEOUT_S", "Item", "MissionServer"]
