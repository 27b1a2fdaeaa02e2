"""Signing, round 2 (issue 11 items 1-3 and 10), real processes over UDP on 127.0.0.1.

One replay table per vehicle across its links; signing timestamps from the clock (and persisted); unsigned
exempt messages never make a peer on a signing link; a quadlink with a key never accepts a bad signature.
"""
from __future__ import annotations

import socket
import time

import pytest

from conftest import free_udp_port, wait_udp_bound
from quadlink.link import MavConnection, SigningState, mavlink, signing_timestamp_now
from quadlink.link.signing import SIGNING_TICKS_PER_S
from faultkit import FlyProc, Gcs, VehicleProc

KEY_HEX = "5e1f0c9a7b3d2e4f60718293a4b5c6d7" "e8f90a1b2c3d4e5f60718293a4b5c6d7"
KEY = bytes.fromhex(KEY_HEX)
WRONG_HEX = "00" * 31 + "01"
pytestmark = pytest.mark.process


def arm_cmd(conn, arm=1.0):
    return conn.mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0, 0, 0, 0)


def stamp(buf) -> int:
    return int.from_bytes(bytes(buf[-12:-6]), "little")


def test_signed_replay_on_another_link_is_refused(tmp_path):
    """Item 1: an ARM captured on link A and replayed byte for byte on link B (same vehicle) is a replay."""
    port_a, port_b = free_udp_port(), free_udp_port()
    gcs = Gcs(key=KEY)
    veh = VehicleProc(tmp_path, "--signing-key", KEY_HEX, "--out", f"udpin:127.0.0.1:{port_a}",
                      "--out", f"udpin:127.0.0.1:{port_b}", "--out", f"udpout:127.0.0.1:{gcs.port}")
    good = MavConnection(f"udpout:127.0.0.1:{port_a}", 255, 190)
    good.setup_signing(KEY, link_id=0)
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        veh.wait_started()
        assert gcs.pump(10.0, until=lambda: bool(gcs.heartbeats))
        arm = arm_cmd(good)
        good.send(arm)
        captured = bytes(arm.get_msgbuf())
        assert gcs.pump(3.0, until=lambda: gcs.armed), "the genuine signed ARM was not accepted"
        good.send(arm_cmd(good, 0.0))
        assert gcs.pump(3.0, until=lambda: not gcs.armed)
        for _ in range(3):                       # the same bytes on the vehicle's other link
            attacker.sendto(captured, ("127.0.0.1", port_b))
            time.sleep(0.1)
        gcs.pump(1.0)
        assert not gcs.armed, "a signed ARM replayed on the other link armed the vehicle"
    finally:
        good.close()
        attacker.close()
        veh.stop()
        gcs.close()
    assert veh.summary()["signature"] == 3


def test_vehicle_signing_timestamps_follow_the_clock_and_are_persisted(tmp_path):
    """Item 2: after seconds up, the vehicle's signing timestamps are the clock (10 us since 2015), not its start
    time + 1 per packet; a stored timestamp ahead of the clock (the clock went back) is never undercut; the
    timestamp is written at exit."""
    gcs = Gcs(key=KEY)
    ts_file = tmp_path / "signing.ts"
    ahead = signing_timestamp_now() + 600 * SIGNING_TICKS_PER_S     # stored value 10 minutes ahead of the clock
    veh = VehicleProc(tmp_path, "--signing-key", KEY_HEX, "--out", f"udpout:127.0.0.1:{gcs.port}")
    veh2 = None
    try:
        veh.wait_started()
        assert gcs.pump(10.0, until=lambda: bool(gcs.heartbeats))
        gcs.pump(3.0)                            # let it be up a while: +1 per packet would now be ~3 s behind
        stamps = [stamp(m.get_msgbuf()) for m in gcs.msgs[-20:]]
        now = signing_timestamp_now()
        assert stamps == sorted(stamps)
        assert abs(stamps[-1] - now) < 0.5 * SIGNING_TICKS_PER_S, (stamps[-1] - now) / SIGNING_TICKS_PER_S
        veh.stop()
        ts_file.write_text(f"{ahead}\n")
        gcs2 = Gcs(key=KEY)
        veh2 = VehicleProc(tmp_path, "--signing-key", KEY_HEX, "--signing-timestamp-file", ts_file,
                           "--out", f"udpout:127.0.0.1:{gcs2.port}", name="vehicle2")
        veh2.wait_started()
        assert gcs2.pump(10.0, until=lambda: bool(gcs2.heartbeats))
        first = stamp(gcs2.msgs[0].get_msgbuf())
        assert first >= ahead, "the vehicle signed below its persisted timestamp"
        last = stamp(gcs2.msgs[-1].get_msgbuf())
        veh2.stop()
        saved = int(ts_file.read_text())
        assert saved >= last, (saved, last)
        gcs2.close()
    finally:
        veh.stop()
        if veh2 is not None:
            veh2.stop()
        gcs.close()


def test_signing_state_is_monotonic_and_follows_the_newest_valid_timestamp():    # process, as its module
    """Item 2, the rules themselves: the outgoing timestamp is max(clock, last + 1, newest valid seen)."""
    t = [1_700_000_000.0]
    st = SigningState(KEY, clock=lambda: t[0])
    a = st.timestamp
    st.timestamp = a + 1                        # what pymavlink does after signing
    t[0] -= 100.0                               # the clock goes back 100 s
    b = st.timestamp
    assert b > a
    st.observe(b + 10 * SIGNING_TICKS_PER_S)    # a correctly signed packet from 10 s ahead
    assert st.timestamp > b + 10 * SIGNING_TICKS_PER_S
    t[0] += 1000.0
    assert st.timestamp == int((t[0] - 1420070400) * SIGNING_TICKS_PER_S)


def test_stale_signed_command_is_refused_fresh_one_accepted(tmp_path):
    """Item 2 (probe): a correctly signed ARM stamped 90 s ago (a new stream) is refused, one stamped now is
    accepted, and one stamped 10 minutes in the future *with a forged signature* moves nothing."""
    port = free_udp_port()
    gcs = Gcs(key=KEY)
    veh = VehicleProc(tmp_path, "--signing-key", KEY_HEX, "--out", f"udpin:127.0.0.1:{port}",
                      "--out", f"udpout:127.0.0.1:{gcs.port}")
    old = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)
    old.setup_signing(KEY, link_id=4, initial_timestamp=signing_timestamp_now() - 90 * SIGNING_TICKS_PER_S)
    good = MavConnection(f"udpout:127.0.0.1:{port}", 255, 191)
    good.setup_signing(KEY, link_id=4)
    try:
        veh.wait_started()
        assert gcs.pump(10.0, until=lambda: bool(gcs.heartbeats))
        for _ in range(3):
            old.send(arm_cmd(old))
            time.sleep(0.1)
        gcs.pump(1.0)
        assert not gcs.armed, "a signed ARM stamped 90 s ago was accepted"
        forged = bytearray(arm_cmd(good).pack(good.mav))
        future = signing_timestamp_now() + 600 * SIGNING_TICKS_PER_S
        forged[-12:-6] = future.to_bytes(6, "little")          # signature no longer matches
        good._sock.sendto(bytes(forged), ("127.0.0.1", port))
        good.send(arm_cmd(good))
        assert gcs.pump(3.0, until=lambda: gcs.armed), "a fresh signed ARM was refused"
        gcs.pump(0.5)
        assert all(stamp(m.get_msgbuf()) < future for m in gcs.msgs[-20:])   # the forgery moved no clock
    finally:
        old.close()
        good.close()
        veh.stop()
        gcs.close()
    assert veh.summary()["signature"] == 4           # 3 stale + 1 forged


def test_unsigned_radio_status_never_evicts_the_keyed_peer(tmp_path):
    """Item 3: unsigned RADIO_STATUS (exempt, accepted) from 24 source ports at ~300/s does not make peers, so the
    keyed GCS on the vehicle's udpin link keeps its telemetry and the senders without the key get nothing."""
    port = free_udp_port()
    veh = VehicleProc(tmp_path, "--signing-key", KEY_HEX, "--out", f"udpin:127.0.0.1:{port}")
    keyed = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)
    keyed.setup_signing(KEY, link_id=1)
    flooders = [MavConnection(f"udpout:127.0.0.1:{port}", 200 + i % 50, 68) for i in range(24)]
    try:
        veh.wait_started()
        hb = keyed.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        keyed.send(hb)
        assert keyed.wait_message("ATTITUDE", 10.0) is not None, "the keyed GCS gets no telemetry"
        got, t_ms = 0, []
        t_end = time.monotonic() + 3.0
        next_hb = 0.0
        while time.monotonic() < t_end:
            for f in flooders:
                f.send(f.mav.radio_status_encode(200, 190, 90, 10, 12, 0, 0))
            if time.monotonic() >= next_hb:
                keyed.send(hb)                   # the keyed GCS's 1 Hz heartbeat
                next_hb = time.monotonic() + 1.0
            for m in keyed.poll(0.07):
                got += 1
                if m.get_type() == "ATTITUDE":
                    t_ms.append(m.time_boot_ms)
        leaked = sum(len(f.poll(0.0)) for f in flooders) + sum(f.stats.rx_datagrams for f in flooders)
    finally:
        keyed.close()
        for f in flooders:
            f.close()
        veh.stop()
    assert leaked == 0, f"senders without the key received {leaked} vehicle datagrams"
    # in vehicle time: ATTITUDE (50 Hz) kept arriving across the flood, no hole longer than 0.5 s
    assert got > 50 and max(b - a for a, b in zip(t_ms, t_ms[1:])) <= 500, (got, t_ms[:5], t_ms[-5:])
    assert veh.summary()["signature"] == 0


def test_keyed_quadlink_refuses_badly_signed_vehicle_without_require_signing(tmp_path):
    """Item 10: `quadlink fly --signing-key K` (no --require-signing) against a vehicle signing with another
    key: every packet is refused (counted), no vehicle is selected, exit 1 after the heartbeat timeout."""
    port = free_udp_port()
    fly = FlyProc(tmp_path, port, "--signing-key", KEY_HEX, "--target", "0", "0", "1", "--hold", "0",
                  "--heartbeat-timeout", "4", report=False)
    wait_udp_bound(port, alive=lambda: fly.p.poll() is None)     # fly's udpin first (was a 0.5 s sleep)
    veh = VehicleProc(tmp_path, "--signing-key", WRONG_HEX, "--out", f"udpout:127.0.0.1:{port}")
    try:
        veh.wait_started()
        rc = fly.wait(60)
    finally:
        veh.stop()
        fly.stop()
    text = fly.text()
    assert rc == 1 and "HEARTBEAT" in text and "wrong signature" in text, text[-2000:]
    assert "-> detect" not in text                    # never selected (let alone armed) the vehicle


def test_quadlink_persists_its_signing_timestamp(tmp_path):
    """Item 2 on quadlink's side: `--signing-timestamp-file` is read at start (it signs above a stored value
    ahead of the clock) and written at exit."""
    port = free_udp_port()
    ts_file = tmp_path / "fly.ts"
    ahead = signing_timestamp_now() + 600 * SIGNING_TICKS_PER_S
    ts_file.write_text(f"{ahead}\n")
    rx = MavConnection(f"udpin:127.0.0.1:{port}", 1, 1)           # stands in for a vehicle: hears fly's heartbeat
    rx.setup_signing(KEY, link_id=2)
    fly = FlyProc(tmp_path, port, "--connect", f"udpout:127.0.0.1:{port}", "--signing-key", KEY_HEX,
                  "--signing-timestamp-file", ts_file, "--heartbeat-timeout", "2.5", "--target", "0", "0", "1",
                  report=False)              # fly needs a target (issue 13); it never gets to fly one here
    try:
        hb = rx.wait_message("HEARTBEAT", 20.0)
        rc = fly.wait(30)
    finally:
        fly.stop()
        rx.close()
    assert hb is not None and stamp(hb.get_msgbuf()) >= ahead, "quadlink signed below its persisted timestamp"
    assert rc == 1 and int(ts_file.read_text()) > stamp(hb.get_msgbuf())
