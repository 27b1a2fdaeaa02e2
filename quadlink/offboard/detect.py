"""Which autopilot is this: the profile (quadlink.autopilots) claiming HEARTBEAT.autopilot, plus what
AUTOPILOT_VERSION says (version, capabilities, whether it is the bundled sim_vehicle).

Only component 1's HEARTBEAT counts. Mode numbers and names, parameter encodings and the rules for arming and
the offboard mode are the profile's (vehicle.profile); what each output needs is quadlink.outputs.
"""
from __future__ import annotations

from dataclasses import dataclass

from quadlink import autopilots
from quadlink.autopilots import SIM_PRODUCT_ID, SIM_VENDOR_ID, version_tuple  # noqa: F401  (re-exported)

PX4, ARDUPILOT = "px4", "ardupilot"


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
