"""Autopilot profiles: one module per autopilot (px4.py, ardupilot.py), shared by `quadlink fly` and
`sim_vehicle`. Every module in this package is imported here and registers its profile, so adding an autopilot
is adding one module (docs/sim_vehicle.md, "Adding an autopilot / an output").

    from quadlink import autopilots
    p = autopilots.by_heartbeat(hb.autopilot)      # or autopilots.by_name("px4")
    p.mode_name(hb.custom_mode), p.offboard_mode(), p.set_mode_params(...), p.hover_thrust_param, ...
"""
from __future__ import annotations

import importlib
import pkgutil

from quadlink.autopilots.base import (PROFILE_ATTRIBUTES, SIM_PRODUCT_ID, SIM_VENDOR_ID,  # noqa: F401
                                      AutopilotProfile, CommandRefused, by_heartbeat, by_name, names,
                                      profiles, register, unregister, version_tuple)

for _m in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    if _m.name != "base":
        importlib.import_module(f"{__name__}.{_m.name}")
