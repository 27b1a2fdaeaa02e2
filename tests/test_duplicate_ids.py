"""Two vehicles with the same system id on one port (issue 11 item 11), real processes over UDP on 127.0.0.1.

quadlink refuses before arming when one system/component id is heard from two addresses (one-line error, exit 3)
and aborts (lands) when a second one appears in flight.
"""
from __future__ import annotations

import time

import pytest

from conftest import free_udp_port, wait_udp_bound
from faultkit import FlyProc, Gcs, VehicleProc

pytestmark = pytest.mark.process
PX4_LAND = (4 << 16) | (6 << 24)


def test_two_vehicles_with_one_system_id_are_refused_before_arming(tmp_path):
    port = free_udp_port()
    fly = FlyProc(tmp_path, port, "--target", "0", "0", "1", "--hold", "0", report=False)
    wait_udp_bound(port, alive=lambda: fly.p.poll() is None)     # fly's udpin first (was a 0.5 s sleep)
    g1, g2 = Gcs(), Gcs()
    v1 = VehicleProc(tmp_path, "--out", f"udpout:127.0.0.1:{port}", "--out", f"udpout:127.0.0.1:{g1.port}",
                     name="v1")
    v2 = VehicleProc(tmp_path, "--out", f"udpout:127.0.0.1:{port}", "--out", f"udpout:127.0.0.1:{g2.port}",
                     name="v2")
    try:
        rc = fly.wait(60)
        g1.pump(0.5)
        g2.pump(0.5)
    finally:
        fly.stop()
        v1.stop()
        v2.stop()
        g1.close()
        g2.close()
    text = fly.text()
    assert rc == 3, text[-2000:]
    err = [ln for ln in text.splitlines() if "FAILED" in ln]
    assert len(err) == 1 and "system 1 component 1 is heard from two addresses" in err[0], text[-2000:]
    assert "-> arm" not in text and not g1.armed and not g2.armed


def test_second_vehicle_with_our_system_id_in_flight_aborts_and_lands(tmp_path):
    port = free_udp_port()
    fly = FlyProc(tmp_path, port, "--target", "0", "0", "2", "--hold", "60", report=False)
    wait_udp_bound(port, alive=lambda: fly.p.poll() is None)     # fly's udpin first (was a 0.5 s sleep)
    g1 = Gcs()
    v1 = VehicleProc(tmp_path, "--out", f"udpout:127.0.0.1:{port}", "--out", f"udpout:127.0.0.1:{g1.port}",
                     name="v1")
    v2 = None
    try:
        fly.wait_for(r"step -> hold", 90)
        t_in = time.monotonic()
        v2 = VehicleProc(tmp_path, "--out", f"udpout:127.0.0.1:{port}", name="v2")
        rc = fly.wait(30)
        t_abort = time.monotonic() - t_in
        assert g1.pump(10.0, until=lambda: g1.custom_mode == PX4_LAND), hex(g1.custom_mode or 0)
    finally:
        fly.stop()
        v1.stop()
        if v2 is not None:
            v2.stop()
        g1.close()
    text = fly.text()
    assert rc == 3 and "heard from two addresses" in text, text[-2000:]
    assert "refused before arming" not in text
    assert t_abort < 15.0, t_abort             # a second vehicle's first heartbeats (1 Hz) after its start-up
