"""Waypoint lists from a CSV file, a QGroundControl plan or a mission downloaded from the autopilot.

CSV: a header naming the columns, NED metres relative to the start, then one waypoint per row:
    north_m,east_m,down_m[,yaw_deg][,hold_s]
QGroundControl .plan (JSON, fileType "Plan"): the mission's SimpleItems are read in order -- NAV_WAYPOINT (16),
NAV_TAKEOFF (22), NAV_LOITER_TIME (19, hold = param 1), NAV_LAND (21, ends the list); latitude/longitude in
params 5/6, altitude in param 7 relative to home (frame 3, MAV_FRAME_GLOBAL_RELATIVE_ALT; frame 0 = AMSL). They
become NED relative to the plan's home (plannedHomePosition), which is where the flight starts. Items the
offboard controller cannot fly (surveys, ROI, camera, DO_ commands) are listed in a one-line error.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

from quadlink.paths.geo import ned_from_geodetic

NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF = 16, 17, 19, 21, 22
FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 1, 2, 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6
FLOWN = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_TIME: "NAV_LOITER_TIME", NAV_TAKEOFF: "NAV_TAKEOFF",
         NAV_LAND: "NAV_LAND", NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM"}
CSV_COLUMNS = ("north_m", "east_m", "down_m", "yaw_deg", "hold_s")


class PathError(ValueError):
    """A path that cannot be flown; the message is one line naming the file, row/item and value."""


@dataclass(frozen=True, slots=True)
class Waypoint:
    """A point to fly to, NED metres relative to the start; yaw None = keep the current heading."""
    north_m: float
    east_m: float
    down_m: float
    yaw_deg: float | None = None
    hold_s: float = 0.0
    land: bool = False                 # land here (the last leg of a plan or mission ending in NAV_LAND)

    def __post_init__(self):
        for name in ("north_m", "east_m", "down_m", "hold_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise PathError(f"waypoint {name} must be a finite number, got {v!r}")
        if self.hold_s < 0:
            raise PathError(f"waypoint hold_s must be >= 0, got {self.hold_s!r}")
        if self.yaw_deg is not None and not (math.isfinite(self.yaw_deg) and abs(self.yaw_deg) <= MAX_ABS_YAW_DEG):
            raise PathError(f"waypoint yaw_deg must be finite and within +-{MAX_ABS_YAW_DEG:g} degrees, "
                            f"got {self.yaw_deg!r}")

    @property
    def ned_m(self) -> tuple[float, float, float]:
        return (self.north_m, self.east_m, self.down_m)


# a path file is read whole and every point checked against the geofence before arming: MAVLink's mission count is
# a uint16 (65,535 items, more than any autopilot stores); before, a 300,000-row CSV took 9 s and 180 MB before the
# first packet, and a 10-million-row one would have taken minutes and gigabytes
MAX_WAYPOINTS = 65_535
# a heading in degrees: ten turns either way. Beyond ~1e16 a float cannot even hold the whole degrees, and 1e308
# flew to whatever heading rounding made of it (not 1e308 mod 360 = 280) -- in fly --yaw, simulate --yaw-deg and here
MAX_ABS_YAW_DEG = 3600.0
MAX_PATH_FILE_BYTES = 64 * 1024 * 1024


def load_waypoints_csv(path: str | Path) -> list[Waypoint]:
    p = Path(path)
    text = _read_text(p)
    rows = list(csv.reader(line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")))
    if len(rows) - 1 > MAX_WAYPOINTS:
        raise PathError(f"{p}: {len(rows) - 1:,} waypoints, at most {MAX_WAYPOINTS:,} (MAVLink's mission count)")
    if not rows:
        raise PathError(f"{p}: empty (expected a header north_m,east_m,down_m[,yaw_deg][,hold_s])")
    header = [h.strip() for h in rows[0]]
    unknown = [h for h in header if h not in CSV_COLUMNS]
    if unknown or header[:3] != list(CSV_COLUMNS[:3]):
        raise PathError(f"{p}: header must be north_m,east_m,down_m[,yaw_deg][,hold_s], got {','.join(header)!r}")
    out = []
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise PathError(f"{p}:{i}: {len(row)} values for {len(header)} columns")
        vals: dict = {}
        for name, cell in zip(header, row):
            cell = cell.strip()
            if name == "yaw_deg" and cell == "":
                vals[name] = None
                continue
            try:
                v = float(cell)
            except ValueError:
                raise PathError(f"{p}:{i}: {name} must be a number, got {cell!r}") from None
            if not math.isfinite(v):
                raise PathError(f"{p}:{i}: {name} must be finite, got {cell!r}")
            vals[name] = v
        try:
            out.append(Waypoint(**vals))
        except PathError as e:
            raise PathError(f"{p}:{i}: {e}") from None
    if not out:
        raise PathError(f"{p}: no waypoints after the header")
    return out


@dataclass(frozen=True, slots=True)
class MissionItem:
    """The fields of MISSION_ITEM_INT the offboard controller reads (x, y: degE7 for global frames, else m)."""
    seq: int
    frame: int
    command: int
    param1: float
    param4: float
    x: float
    y: float
    z: float


def waypoints_from_mission(items: list[MissionItem], home: tuple[float, float, float],
                           start_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                           source: str = "mission") -> list[Waypoint]:
    """Mission items -> waypoints relative to the start. home = (lat_deg, lon_deg, alt_m AMSL) of the home position;
    start_ned_m = the start's NED position relative to home (the vehicle's local position when it begins)."""
    lat0, lon0, alt0 = home
    out: list[Waypoint] = []
    bad = [f"#{it.seq} command {it.command}" for it in items if it.command not in FLOWN]
    if bad:
        raise PathError(f"{source}: items the offboard controller cannot fly: {', '.join(bad[:5])}"
                        f"{' ...' if len(bad) > 5 else ''} (it flies NAV_WAYPOINT/TAKEOFF/LOITER_TIME/LAND)")
    for it in items:
        if it.frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT):
            lat, lon = (it.x / 1e7, it.y / 1e7) if abs(it.x) > 1000 or abs(it.y) > 1000 else (it.x, it.y)
            if it.command != NAV_LAND and not (abs(lat) <= 90.0 and abs(lon) <= 180.0):   # NaN too: nowhere
                raise PathError(f"{source}: item #{it.seq}: latitude/longitude {lat!r}, {lon!r} outside "
                                f"[-90, 90] x [-180, 180] degrees")
            alt = it.z + (alt0 if it.frame in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT) else 0.0)
            if it.command == NAV_LAND or (lat == 0 and lon == 0):     # "here": no horizontal position given
                n, e = (out[-1].north_m, out[-1].east_m) if out else (0.0, 0.0)
                n, e = n + start_ned_m[0], e + start_ned_m[1]
                d = -(alt - alt0) if it.command != NAV_LAND else 0.0
            else:
                n, e, d = ned_from_geodetic(lat, lon, alt, lat0, lon0, alt0)
        elif it.frame == FRAME_LOCAL_NED:
            n, e, d = it.x, it.y, it.z
        else:
            raise PathError(f"{source}: item #{it.seq}: frame {it.frame} not supported (global, relative-alt or local NED)")
        rel = (n - start_ned_m[0], e - start_ned_m[1], d - start_ned_m[2])
        yaw = None if not math.isfinite(it.param4) or it.command == NAV_LAND else it.param4
        hold = it.param1 if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and math.isfinite(it.param1) else 0.0
        out.append(Waypoint(*rel, yaw_deg=yaw, hold_s=max(hold, 0.0), land=it.command == NAV_LAND))
        if it.command in (NAV_LAND, NAV_LOITER_UNLIM):
            break
    if not out:
        raise PathError(f"{source}: no flyable items")
    return out


def load_plan(path: str | Path) -> list[Waypoint]:
    """A QGroundControl .plan's mission -> waypoints relative to its planned home (= the start)."""
    p = Path(path)
    try:
        doc = json.loads(_read_text(p))
    except json.JSONDecodeError as e:
        raise PathError(f"{p}: not JSON (line {e.lineno}: {e.msg})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan" or not isinstance(doc.get("mission"), dict):
        raise PathError(f"{p}: not a QGroundControl plan (fileType 'Plan' with a 'mission' section)")
    mission = doc["mission"]
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3 and all(isinstance(v, (int, float)) for v in home)):
        raise PathError(f"{p}: mission.plannedHomePosition must be [lat, lon, alt]")
    if isinstance(home[0], bool) or not (abs(home[0]) <= 90 and abs(home[1]) <= 180 and math.isfinite(home[2])):
        raise PathError(f"{p}: mission.plannedHomePosition {home!r}: latitude/longitude outside [-90, 90] x "
                        f"[-180, 180] degrees or altitude not finite")
    items = []
    raw = mission.get("items", [])
    if isinstance(raw, list) and len(raw) > MAX_WAYPOINTS:
        raise PathError(f"{p}: {len(raw):,} mission items, at most {MAX_WAYPOINTS:,} (MAVLink's mission count)")
    for k, it in enumerate(raw):
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            kind = it.get("complexItemType", it.get("type")) if isinstance(it, dict) else type(it).__name__
            raise PathError(f"{p}: mission item {k + 1} is a {kind!r}; only simple items can be flown offboard")
        prm = it.get("params", [])
        if not (isinstance(prm, list) and len(prm) == 7):
            raise PathError(f"{p}: mission item {k + 1}: params must be a list of 7")
        where = f"{p}: mission item {k + 1}"
        num = [_plan_number(f"{where}: params[{i}]", v) for i, v in enumerate(prm)]
        items.append(MissionItem(k, _plan_int(f"{where}: frame", it.get("frame", FRAME_GLOBAL_RELATIVE_ALT)),
                                 _plan_int(f"{where}: command", it.get("command", -1)),
                                 num[0], num[3], num[4], num[5], num[6]))
    return waypoints_from_mission(items, (float(home[0]), float(home[1]), float(home[2])), source=str(p))


def _read_text(p: Path) -> str:
    try:
        if p.stat().st_size > MAX_PATH_FILE_BYTES:
            raise PathError(f"{p}: {p.stat().st_size:,} bytes, at most {MAX_PATH_FILE_BYTES:,} for a path file")
        return p.read_text(encoding="utf-8")
    except OSError as e:
        raise PathError(f"{p}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise PathError(f"{p}: not a UTF-8 text file (byte {e.start}: {e.reason})") from None


def _plan_number(where: str, v) -> float:
    """A .plan parameter: null (QGC's 'unset') -> NaN, else a JSON number (not a string, list or boolean)."""
    if v is None:
        return float("nan")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isinf(v):
        raise PathError(f"{where} must be a finite number or null, got {v!r}"[:200])
    return float(v)


def _plan_int(where: str, v) -> int:
    if isinstance(v, float) and v.is_integer():         # 3.0 from a tool that writes every number as a float
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise PathError(f"{where} must be an integer, got {v!r}"[:200])
    return v
