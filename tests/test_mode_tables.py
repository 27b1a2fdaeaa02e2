"""The profiles' copy of pymavlink.mavutil's mode tables (quadlink.autopilots.base.PymavlinkModes) equals the
installed mavutil's, entry by entry and both ways; and neither process imports mavutil any more (it cost each
process start ~0.1 s of CPU: both full dialects, ssl, mavexpression)."""
from __future__ import annotations

import subprocess
import sys

from pymavlink import mavutil

from quadlink.autopilots.base import PymavlinkModes


def _custom_names(ns) -> dict:
    return {k: getattr(ns, k) for k in dir(ns) if k.startswith("PX4_CUSTOM_")}


def test_tables_equal_pymavlinks():
    assert PymavlinkModes.mode_mapping_acm == dict(mavutil.mode_mapping_acm)
    assert PymavlinkModes.px4_map == {k: tuple(v) for k, v in mavutil.px4_map.items()}
    assert _custom_names(PymavlinkModes) == _custom_names(mavutil)


def test_no_process_imports_mavutil():
    code = ("import sys, sim_vehicle.cli, sim_vehicle.vehicle, quadlink.cli.main, quadlink.cli.fly, "
            "quadlink.offboard.flight; print(sorted(m for m in sys.modules if m.startswith('pymavlink.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert "pymavlink.mavutil" not in out.stdout and "pymavlink.dialects.v20.ardupilotmega" in out.stdout
