"""Who is talking: a MAVLink (system id, component id) heard from two network addresses at once.

Two vehicles with the same system id on one port (two `sim-vehicle` started by mistake, a second autopilot on the
network with the default id 1, a forwarder re-sending the vehicle's traffic) look like one vehicle to a MAVLink
client that keys on ids alone: quadlink would fly both on mixed telemetry. MAVLink has no rule for this (ids are
configured, not negotiated); the safe reaction is to refuse before arming and to stop (land) if it appears in
flight. `SourceWatch.note(msg, now)` is called for every received message; an address counts as live for
LIVE_S seconds after it was last heard (a vehicle restarted on a new port replaces the old address once the old
one has been silent that long). Messages without an address (a tcp client link: one peer) are not watched, nor
are HEARTBEATs of other systems than the vehicle flown (`target_system`, once chosen) and of components that are no
autopilot (MAV_AUTOPILOT_INVALID: ground stations, companions): before, any unsigned sender with any ids -- two
ports sending HEARTBEAT as system 250 -- aborted a flight (exit 3, LAND) as "two vehicles use the same ids".
"""
from __future__ import annotations

from quadlink.link import mavlink

MAV_AUTOPILOT_INVALID = mavlink.MAV_AUTOPILOT_INVALID

LIVE_S = 3.0          # >= 2 heartbeat periods (1 Hz) of a vehicle that sends nothing else
MAX_IDS = 512         # bound on the table (hostile input must not grow it without limit)


class SourceWatch:
    def __init__(self, live_s: float = LIVE_S):
        self.live_s = live_s
        self._seen: dict = {}          # (sysid, compid) -> {addr: last heard}
        self.conflict: tuple | None = None   # ((sysid, compid), addr_a, addr_b) first seen

    def note(self, m, now: float, target_system: int | None = None) -> bool:
        """Record m's sender (a HEARTBEAT); True if its (sysid, compid) is live on another address too."""
        addr = getattr(m, "_addr", None)
        if addr is None or getattr(m, "autopilot", None) == MAV_AUTOPILOT_INVALID:
            return False
        key = (m.get_srcSystem(), m.get_srcComponent())
        if target_system is not None and key[0] != target_system:
            return False
        addrs = self._seen.get(key)
        if addrs is None:
            if len(self._seen) >= MAX_IDS:
                self._seen.clear()
            self._seen[key] = {addr: now}
            return False
        addrs[addr] = now
        if len(addrs) == 1:
            return False
        for a, t in list(addrs.items()):
            if now - t > self.live_s:
                del addrs[a]
        if len(addrs) > 1:
            if self.conflict is None:
                others = [a for a in addrs if a != addr]
                self.conflict = (key, others[0], addr)
            return True
        return False

    def describe(self) -> str:
        (sysid, compid), a, b = self.conflict
        return (f"system {sysid} component {compid} is heard from two addresses ({_fmt(a)} and {_fmt(b)}): "
                f"two vehicles (or a forwarder) use the same MAVLink ids on this link; give each its own "
                f"system id")


def _fmt(addr) -> str:
    return f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) and len(addr) == 2 else str(addr)
