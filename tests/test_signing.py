"""MAVLink 2 signing end to end with real processes over UDP on 127.0.0.1 (reference §5).

sim_vehicle with --signing-key acts only on correctly signed packets (RADIO_STATUS excepted), counts the
rejections and reports them at exit; the key never appears in its output; replayed signed packets are refused.
"""
from __future__ import annotations

import time

import pytest

from conftest import PYTHON, REPO
from quadlink.link import MavConnection, mavlink, signing_timestamp_now
from faultkit import Gcs, VehicleProc

KEY_HEX = "a1b2c3d4e5f60718293a4b5c6d7e8f90" "0f1e2d3c4b5a69788796a5b4c3d2e1f0"
KEY = bytes.fromhex(KEY_HEX)
WRONG = bytes(32)


def arm_cmd(conn, arm=1.0):
    return conn.mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0, 0, 0, 0)


def acks(conn, duration_s):
    out = []
    t_end = time.monotonic() + duration_s
    while time.monotonic() < t_end:
        out += [m for m in conn.poll(0.02) if m.get_type() == "COMMAND_ACK"]
    return out


@pytest.fixture
def signed_vehicle(tmp_path, free_port_pair=None):
    """A PX4-personality vehicle with signing on: udpin command port + a GCS listener (udpout to it)."""
    from conftest import free_udp_port
    cmd_port = free_udp_port()
    gcs = Gcs(key=KEY)
    veh = VehicleProc(tmp_path, "--signing-key", KEY_HEX, "--signing-link-id", "3",
                      "--out", f"udpin:127.0.0.1:{cmd_port}", "--out", f"udpout:127.0.0.1:{gcs.port}")
    try:
        veh.wait_started()
        assert gcs.pump(10.0, until=lambda: bool(gcs.heartbeats)), "no signed heartbeat from the vehicle"
        yield veh, gcs, cmd_port
    finally:
        veh.stop()
        gcs.close()


def test_unsigned_and_wrong_key_refused_signed_accepted_and_counted(signed_vehicle):
    veh, gcs, port = signed_vehicle
    unsigned = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)
    wrong = MavConnection(f"udpout:127.0.0.1:{port}", 255, 191)
    wrong.setup_signing(WRONG, link_id=1)
    good = MavConnection(f"udpout:127.0.0.1:{port}", 255, 192)
    good.setup_signing(KEY, link_id=2)
    try:
        for _ in range(3):
            unsigned.send(arm_cmd(unsigned))
            wrong.send(arm_cmd(wrong))
            time.sleep(0.1)
        for _ in range(5):           # RADIO_STATUS is exempt (ArduPilot does so): accepted unsigned
            unsigned.send(unsigned.mav.radio_status_encode(200, 190, 90, 10, 12, 0, 0))
        gcs.pump(1.5)
        assert not gcs.armed, "an unsigned or wrongly signed ARM armed the vehicle"
        assert acks(unsigned, 0.2) == [] and acks(wrong, 0.2) == []     # not even acknowledged
        good.send(arm_cmd(good))
        a = acks(good, 2.0)
        assert [m.result for m in a] == [mavlink.MAV_RESULT_ACCEPTED], a
        assert gcs.pump(2.0, until=lambda: gcs.armed)
        good.send(arm_cmd(good, 0.0))
        assert gcs.pump(2.0, until=lambda: not gcs.armed)
    finally:
        for c in (unsigned, wrong, good):
            c.close()
    veh.stop()
    s = veh.summary()
    assert s["signature"] == 6, s          # 3 unsigned + 3 wrong-key ARMs; the 5 RADIO_STATUS were let in
    assert s["handler_errors"] == 0


def test_vehicle_telemetry_is_signed_with_link_id_and_current_timestamps(signed_vehicle):
    veh, gcs, port = signed_vehicle
    gcs.pump(1.0)
    st = gcs.conn.mav.signing
    assert st.goodsig_count > 20 and st.badsig_count == 0 and st.unsigned_count == 0
    stamps = []
    for m in gcs.msgs[-50:]:
        buf = m.get_msgbuf()
        assert buf[2] & mavlink.MAVLINK_IFLAG_SIGNED and buf[-13] == 3        # --signing-link-id 3
        stamps.append(int.from_bytes(buf[-12:-6], "little"))
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)    # strictly increasing
    now = signing_timestamp_now()
    assert abs(stamps[-1] - now) < 10 * 100_000, (stamps[-1], now)          # 10 us ticks, within 10 s of now


def test_replayed_signed_command_is_refused(signed_vehicle):
    veh, gcs, port = signed_vehicle
    good = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)
    good.setup_signing(KEY, link_id=0)
    attacker = MavConnection(f"udpout:127.0.0.1:{port}", 200, 1)
    try:
        arm = arm_cmd(good)
        good.send(arm)
        captured = bytes(arm.get_msgbuf())       # what an eavesdropper on the link records
        assert gcs.pump(2.0, until=lambda: gcs.armed)
        good.send(arm_cmd(good, 0.0))
        assert gcs.pump(2.0, until=lambda: not gcs.armed)
        for _ in range(3):
            attacker._sock.sendto(captured, ("127.0.0.1", port))
            time.sleep(0.1)
        gcs.pump(1.0)
        assert not gcs.armed, "a replayed signed ARM was accepted"
    finally:
        good.close()
        attacker.close()
    veh.stop()
    assert veh.summary()["signature"] == 3


@pytest.mark.parametrize("form", ["hex", "file"])
def test_key_never_echoed(tmp_path, form):
    from conftest import free_udp_port
    arg = KEY_HEX
    if form == "file":
        f = tmp_path / "key.txt"
        f.write_text(KEY_HEX + "\n")
        arg = f"@{f}"
    veh = VehicleProc(tmp_path, "--signing-key", arg, "--out", f"udpin:127.0.0.1:{free_udp_port()}")
    try:
        veh.wait_started()
        time.sleep(0.3)
    finally:
        veh.stop()
    text = veh.text()
    assert "signing on" in text and "loopback only" in text
    assert KEY_HEX.lower() not in text.lower() and KEY_HEX[:16].lower() not in text.lower()


@pytest.mark.parametrize("bad", [KEY_HEX[:-1], KEY_HEX[:-2] + "zz"])
def test_bad_key_is_one_line_error_without_the_value(bad):
    import subprocess
    r = subprocess.run([PYTHON, "-m", "sim_vehicle", "--signing-key", bad], capture_output=True, text=True,
                       cwd=REPO, timeout=30)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "64 hex" in r.stderr
    assert bad[:16] not in r.stderr


# ---------------------------------------------------------------------- quadlink fly with signing
# A real-time flight on the wall clock: `realtime` (session 16's clean-clone pair, load 12-14: fly's tick-rate watchdog aborted at 121 of 250
# ticks/s in the hold).
@pytest.mark.realtime
def test_signed_flight_end_to_end(tmp_path):
    from faultkit import start_pair
    procs = []
    try:
        fly, veh, gcs = start_pair(tmp_path, procs, report=True,
                                   veh_args=["--signing-key", KEY_HEX],
                                   fly_args=["--target", "0", "0", "2", "--hold", "0.5", "--no-land",
                                             "--signing-key", KEY_HEX, "--signing-link-id", "5",
                                             "--require-signing"])
        rc = fly.wait(40)
        text = fly.text()
        assert rc == 0 and "step -> hold" in text, text[-3000:]
        veh.stop()
        s = veh.summary()
        assert s["signature"] == 0 and s["rx_ok"] > 500, s      # every packet fly sent was correctly signed
        link = fly.metrics()["link"]
        assert link["rx_sig_rejected"] == 0 and link["rx_packets"] > 500, link
        assert KEY_HEX not in text and KEY_HEX not in veh.text()
    finally:
        for p in reversed(procs):
            p.stop() if hasattr(p, "stop") else p.close()


def test_require_signing_refuses_an_unsigned_vehicle(tmp_path):
    """In-process Flight (short heartbeat timeout) against a real, unsigned sim_vehicle process."""
    from conftest import free_udp_port
    from quadlink.offboard.flight import Flight, FlyConfig
    port = free_udp_port()
    cfg = FlyConfig(connect=f"udpin:127.0.0.1:{port}", signing_key=KEY, require_signing=True,
                    heartbeat_timeout_s=2.5, quiet=True)
    fl = Flight(cfg)
    fl.conn = MavConnection(cfg.connect, cfg.source_system, cfg.source_component)
    fl._own_conn = True
    veh = VehicleProc(tmp_path, "--out", f"udpout:127.0.0.1:{port}")
    try:
        veh.wait_started()
        res = fl.run()
    finally:
        veh.stop()
    assert res.code != 0 and "HEARTBEAT" in res.reason, res.reason
    assert res.stats["rx_sig_rejected"] > 20 and res.stats["rx_packets"] == 0, res.stats
    assert fl.vehicle is None                       # never even picked a vehicle to fly


def test_fly_bad_key_is_one_line_error_without_the_value():
    import subprocess
    bad = KEY_HEX[:40] + "xyz"
    # fly needs a target (issue 13): give it one so the key is what gets refused
    r = subprocess.run([PYTHON, "-m", "quadlink", "fly", "--target", "0", "0", "-3", "--signing-key", bad],
                       capture_output=True, text=True,
                       cwd=REPO, timeout=30)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "64 hex" in r.stderr, r.stderr
    assert bad[:16] not in r.stderr
    r = subprocess.run([PYTHON, "-m", "quadlink", "fly", "--target", "0", "0", "-3", "--require-signing"],
                       capture_output=True, text=True,
                       cwd=REPO, timeout=30)
    assert r.returncode == 2 and "--require-signing needs --signing-key" in r.stderr
