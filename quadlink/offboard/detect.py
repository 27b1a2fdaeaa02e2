"""Which autopilot is this: the profile (quadlink.autopilots) claiming HEARTBEAT.autopilot, plus what
AUTOPILOT_VERSION says (version, capabilities, whether it is the bundled sim_vehicle).

Only component 1's HEARTBEAT counts. Mode numbers and names, parameter encodings and the rules for arming and
the offboard mode are the profile's (vehicle.profile); what each output needs is quadlink.outputs.

Which system is flown (VehiclePicker): the first autopilot HEARTBEAT (component 1, not MAV_AUTOPILOT_INVALID), as
pymavlink's mavutil takes its target_system from the HEARTBEATs it accepts. With a signing key and unsigned input
allowed (no --require-signing), pymavlink's allow_unsigned_callback lets an unsigned HEARTBEAT through as readily as
a signed one, so whoever speaks first unsigned (a spoofer, another vehicle on the network) would be picked although
the user said the link is signed. quadlink prefers a vehicle that proves it holds the key: a correctly signed
autopilot HEARTBEAT picks at once; an unsigned one only after UNSIGNED_GRACE_S (two heartbeat periods) without a
signed one, and not while a system that signs (any signed packet from its component 1) has yet to send its
HEARTBEAT. Once a signed HEARTBEAT picked the vehicle, every unsigned packet is refused at the link, as with
--require-signing (offboard/flight.py's allow-unsigned policy): nothing unsigned is that vehicle, and a spoofer's
unsigned ATTITUDE, COMMAND_ACK or PARAM_VALUE with its ids is dropped. A vehicle picked unsigned is said once in the
log (it does not sign: stock PX4 <= 1.16; --require-signing refuses it).
"""
from __future__ import annotations

from dataclasses import dataclass

from quadlink import autopilots
from quadlink.link import mavlink
from quadlink.autopilots import SIM_PRODUCT_ID, SIM_VENDOR_ID, version_tuple  # noqa: F401  (re-exported)

PX4, ARDUPILOT = "px4", "ardupilot"
UNSIGNED_GRACE_S = 2.0          # with a key: how long an unsigned autopilot HEARTBEAT waits for a signed one [s]


def mode_name(autopilot: str, custom_mode: int) -> str:
    return autopilots.by_name(autopilot).mode_name(custom_mode)


@dataclass
class Vehicle:
    """What we know about the autopilot we fly."""

    autopilot: str                 # profile name (quadlink.autopilots.names())
    system: int
    component: int
    mav_type: int
    version: tuple | None = None   # (major, minor, patch) from AUTOPILOT_VERSION, None if it never came
    capabilities: int | None = None
    bundled_sim: bool = False      # AUTOPILOT_VERSION says: quadlink's own sim_vehicle

    @property
    def profile(self) -> autopilots.AutopilotProfile:
        return autopilots.by_name(self.autopilot)

    @property
    def label(self) -> str:
        v = ".".join(map(str, self.version)) if self.version else "version unknown"
        name = self.profile.label
        if self.bundled_sim:
            name = f"sim_vehicle as {name}"
        return f"{name} ({v}), system {self.system} component {self.component}"

    def mode_name(self, custom_mode: int) -> str:
        return self.profile.mode_name(custom_mode)

    def offboard_mode(self, gps: bool = True) -> int:
        """custom_mode of the mode we fly in."""
        return self.profile.offboard_mode(gps)

    def in_mode(self, custom_mode: int, mode: int) -> bool:
        return self.profile.in_mode(custom_mode, mode)

    def armable_mode(self, custom_mode: int) -> bool:
        return self.profile.armable(custom_mode)

    def identify(self, version_msg) -> None:
        """Fill version, capabilities and bundled_sim from an AUTOPILOT_VERSION message."""
        self.version = version_tuple(version_msg.flight_sw_version)
        self.capabilities = version_msg.capabilities
        self.bundled_sim = (version_msg.vendor_id, version_msg.product_id) == (SIM_VENDOR_ID, SIM_PRODUCT_ID)


def from_heartbeat(hb_msg_autopilot: int, system: int, component: int, mav_type: int,
                   forced: str = "auto") -> Vehicle:
    """Vehicle from the autopilot HEARTBEAT; `forced` (a profile name) overrides, 'auto' detects."""
    detected = autopilots.by_heartbeat(hb_msg_autopilot)
    if forced != "auto":
        want = autopilots.by_name(forced)
        if detected is not None and detected is not want:
            raise ValueError(f"--autopilot {forced} given but the vehicle's HEARTBEAT says {detected.label} "
                             f"(autopilot={hb_msg_autopilot})")
        detected = want
    if detected is None:
        known = ", ".join(f"{p.label} ({p.mav_autopilot})" for p in autopilots.profiles())
        raise ValueError(f"unsupported autopilot in HEARTBEAT (autopilot={hb_msg_autopilot}); this controller "
                         f"flies {known}; use --autopilot {'|'.join(autopilots.names())} to force")
    return Vehicle(detected.name, system, component, mav_type)


class VehiclePicker:
    """Which system's autopilot HEARTBEAT picks the vehicle (module docstring). offer(m, now) for every message
    until it returns a system id; then `signed` says whether the vehicle proved the key."""

    def __init__(self, prefer_signed: bool, grace_s: float = UNSIGNED_GRACE_S):
        self.prefer_signed, self.grace_s = prefer_signed, grace_s
        self._unsigned: tuple | None = None     # (system, first heard [s]) of the first unsigned autopilot HEARTBEAT
        self._signing: set = set()              # systems whose component 1 sent a correctly signed packet
        self.signed = False                     # the pick came from a correctly signed HEARTBEAT

    def offer(self, m, now: float) -> int | None:
        hdr = m._header
        is_autopilot_hb = (hdr.msgId == mavlink.MAVLINK_MSG_ID_HEARTBEAT and hdr.srcComponent == 1
                           and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID)
        if not self.prefer_signed:
            return hdr.srcSystem if is_autopilot_hb else None
        signed = bool(getattr(m, "_signed", False))     # light / fast-path messages exist on unsigned links only
        if signed and hdr.srcComponent == 1:
            self._signing.add(hdr.srcSystem)
        if is_autopilot_hb:
            if signed:
                self.signed = True
                return hdr.srcSystem
            if self._unsigned is None:
                self._unsigned = (hdr.srcSystem, now)
        u = self._unsigned
        if u is not None and now - u[1] >= self.grace_s and not (self._signing - {u[0]}):
            return u[0]
        return None

    @property
    def unsigned_first(self) -> int | None:
        """The system of the first unsigned autopilot HEARTBEAT heard (with prefer_signed), None if none was."""
        return None if self._unsigned is None else self._unsigned[0]
