"""Unsigned HEARTBEATs from hundreds of source ports at a vehicle's udpin link (real sim-vehicle process, real UDP on
127.0.0.1) while a ground station listens: each new sender used to take the place of the least recently heard peer,
so the GCS (one HEARTBEAT a second) was pushed out within milliseconds of each of its heartbeats and got 4.75
ATTITUDE/s of the vehicle's 100 (and the vehicle streamed to the attacker's 16 addresses instead). Now a peer gives
its place only after PEER_SILENT_S of silence (quadlink/link/connection.py); judged in vehicle time."""
from __future__ import annotations

import socket
import threading
import time

import pytest

from conftest import free_udp_port
from faultkit import VehicleProc, procs, start_pair  # noqa: F401 (fixture)
from quadlink.link import MavConnection, mavlink as ml

pytestmark = pytest.mark.process


def _attitude_times(gcs: MavConnection, duration_s: float) -> list:
    """time_boot_ms of every vehicle ATTITUDE the GCS receives in duration_s, HEARTBEAT sent at 1 Hz."""
    out, t_end, next_hb = [], time.monotonic() + duration_s, 0.0
    while time.monotonic() < t_end:
        if time.monotonic() >= next_hb:
            gcs.send(gcs.mav.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            next_hb = time.monotonic() + 1.0
        out += [m.time_boot_ms for m in gcs.poll(0.02) if m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1]
    return out


def _rate_and_gap(times_ms: list) -> tuple:
    """(ATTITUDE per vehicle second, largest gap [vehicle s]) over the received stamps."""
    if len(times_ms) < 2:
        return 0.0, float("inf")
    span_s = (times_ms[-1] - times_ms[0]) / 1000.0
    gap_s = max(b - a for a, b in zip(times_ms, times_ms[1:])) / 1000.0
    return (len(times_ms) - 1) / span_s, gap_s


def test_senders_from_many_ports_cannot_push_a_live_gcs_out(tmp_path):
    vport = free_udp_port()
    veh = VehicleProc(tmp_path, "--out", f"udpin:127.0.0.1:{vport}")
    gcs = None
    stop = threading.Event()
    sent = [0]

    def attacker():
        mav = ml.MAVLink(None, 250, 1)
        hb = mav.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
        socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(200)]
        try:
            while not stop.is_set():
                socks[sent[0] % len(socks)].sendto(hb, ("127.0.0.1", vport))
                sent[0] += 1
                time.sleep(0.002)
        finally:
            for s in socks:
                s.close()

    try:
        veh.wait_started()
        gcs = MavConnection(f"udpout:127.0.0.1:{vport}", 255, 190)
        quiet = _rate_and_gap(_attitude_times(gcs, 3.0))
        t = threading.Thread(target=attacker, daemon=True)
        t.start()
        under = _rate_and_gap(_attitude_times(gcs, 4.0))
        t_cap = time.monotonic() + 30.0
        while sent[0] < 500 and time.monotonic() < t_cap:   # a busy machine sends slower: attack, and judge, longer
            w = _rate_and_gap(_attitude_times(gcs, 2.0))
            under = (min(under[0], w[0]), max(under[1], w[1]))   # the worst window counts
        stop.set()
        t.join(2.0)
    finally:
        stop.set()
        if gcs is not None:
            gcs.close()
        veh.stop()
    print(f"GCS ATTITUDE: quiet {quiet[0]:.1f}/s (gap {quiet[1]:.3f} s), with {sent[0]} HEARTBEATs from 200 ports "
          f"{under[0]:.1f}/s (gap {under[1]:.3f} s), vehicle time")
    assert sent[0] >= 500
    # before: 4.75 ATTITUDE per second, gaps of ~1 s (between the GCS's own heartbeats)
    assert under[0] >= 0.8 * quiet[0] and under[1] <= 0.2, (quiet, under)
    assert veh.summary()["handler_errors"] == 0


@pytest.mark.realtime
def test_a_foreign_system_from_many_ports_does_not_end_a_flight(tmp_path, procs):
    """HEARTBEATs of another system (250, an autopilot's HEARTBEAT) from 200 source ports at quadlink fly's udpin
    port during a hold. Before: abort, exit 3, LAND ("system 250 component 1 is heard from two addresses: two
    vehicles use the same MAVLink ids"): any unsigned sender could end any flight; and the 200 senders could push
    the vehicle out of quadlink's peers (its setpoints then went to them). Now the flight completes; the same ids
    as the flown vehicle from two addresses still abort (tests/test_duplicate_ids.py)."""
    fly, veh, gcs = start_pair(tmp_path, procs, fly_args=["--target", 0, 0, 2, "--hold", 6, "--no-land",
                                                          "--max-rtt-ms", "0"], gcs=False)
    fly.wait_for(r"step -> hold", 60.0)
    sent = [0]
    mav = ml.MAVLink(None, 250, 1)
    hb = mav.heartbeat_encode(ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_PX4, 0, 0, 3).pack(mav)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(200)]
    try:
        t_end = time.monotonic() + 3.0
        # 3 s, longer (up to 2 s more, still inside the 6 s hold) on a busy machine until 500 have gone out
        while time.monotonic() < t_end or (sent[0] < 500 and time.monotonic() < t_end + 2.0):
            socks[sent[0] % len(socks)].sendto(hb, ("127.0.0.1", fly.port))
            sent[0] += 1
            time.sleep(0.002)
    finally:
        for s in socks:
            s.close()
    rc = fly.wait(60.0)
    text = fly.text()
    assert sent[0] >= 500
    assert rc == 0 and "hold -> done" in text and "two addresses" not in text, text[-3000:]
