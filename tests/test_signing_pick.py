"""With a signing key (unsigned input allowed: no --require-signing), which HEARTBEAT picks the vehicle quadlink
flies: a real sim_vehicle process and an unsigned spoofer socket, both sending to quadlink's udpin port.

pymavlink's mavutil takes its target_system from any HEARTBEAT its allow_unsigned_callback lets through, so an
unsigned sender that speaks first was picked although the user said the link is signed (docs/reliability.md,
"Left"). Now (quadlink/offboard/detect.py VehiclePicker) a correctly signed autopilot HEARTBEAT wins; an unsigned
one picks only after UNSIGNED_GRACE_S without a signed one (a vehicle that does not sign still flies); and once a
signed HEARTBEAT picked the vehicle, unsigned input is refused as with --require-signing.
"""
from __future__ import annotations

import socket
import threading
import time

import pytest

from conftest import free_udp_port
from faultkit import VehicleProc
from quadlink.link import MavConnection, mavlink
from quadlink.offboard.detect import UNSIGNED_GRACE_S
from quadlink.offboard.flight import Flight, FlyConfig

KEY_HEX = "a1b2c3d4e5f60718293a4b5c6d7e8f90" "0f1e2d3c4b5a69788796a5b4c3d2e1f0"
KEY = bytes.fromhex(KEY_HEX)
SPOOF_SYSID = 7


class Spoofer:
    """An unsigned sender aiming at quadlink's port: autopilot HEARTBEATs as SPOOF_SYSID (or, with `ids`,
    ATTITUDEs claiming the vehicle's ids) every 50 ms from its own socket, until stopped."""

    def __init__(self, port: int, attitude_as: int | None = None):
        self.conn = MavConnection(f"udpout:127.0.0.1:{port}", attitude_as or SPOOF_SYSID, 1)
        self.attitude_as, self.sent = attitude_as, 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        mav = self.conn.mav
        while not self._stop.is_set():
            if self.attitude_as is None:
                self.conn.send(mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                                    mavlink.MAV_STATE_STANDBY))
            else:
                self.conn.send(mav.attitude_encode(1000 + 50 * self.sent, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            self.sent += 1
            self._stop.wait(0.05)

    def stop(self):
        self._stop.set()
        self._t.join(2.0)
        self.conn.close()


class GatedRelay:
    """The vehicle's datagrams to quadlink's port (and quadlink's replies back), the vehicle's dropped until
    `open_when()` is true: so quadlink hears the spoofer's HEARTBEATs first, however long either took to start."""

    def __init__(self, port: int, open_when):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port, self.to, self.open_when = self.sock.getsockname()[1], ("127.0.0.1", port), open_when
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        vehicle = None
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            if addr == self.to:                    # quadlink's replies go back to the vehicle
                if vehicle is not None:
                    self.sock.sendto(data, vehicle)
            else:
                vehicle = addr
                if self.open_when():
                    self.sock.sendto(data, self.to)

    def stop(self):
        self._stop.set()
        self._t.join(2.0)
        self.sock.close()


def _connect(port: int, *veh_args, tmp_path, spoof_first: bool = False, attitude_as: int | None = None):
    """quadlink's connect phase (heartbeat -> detect -> configure -> telemetry) in-process, keyed."""
    # stale_s 10: this phase only listens (no streams asked yet), so a slow vehicle's default streams on a busy
    # machine must not abort it; what is judged is which packets the link refuses
    cfg = FlyConfig(connect=f"udpin:127.0.0.1:{port}", signing_key=KEY, heartbeat_timeout_s=15.0, quiet=True,
                    stale_s=10.0)
    fl = Flight(cfg)
    fl.open_link()
    spoofer = Spoofer(port) if spoof_first else None
    relay = GatedRelay(port, open_when=lambda: spoofer.sent >= 3) if spoof_first else None
    veh = VehicleProc(tmp_path, "--out", f"udpout:127.0.0.1:{relay.port if relay else port}", *veh_args)
    t0 = time.monotonic()
    try:
        veh.wait_started()
        if attitude_as is not None:
            spoofer = Spoofer(port, attitude_as=attitude_as)
        fl.connect_phase()
        picked_after_s = time.monotonic() - t0
        if attitude_as is not None:
            n0 = fl.conn.stats.rx_sig_rejected
            # before the pick unsigned input is still allowed (the vehicle has not proved the key yet): a spoofed
            # ATTITUDE that arrives then meets the telemetry checks; after it, none may (counted from here)
            fl.rejected_at_pick = fl.tel.rejected
            try:                                   # keep receiving while the spoofer claims the vehicle's ids
                fl._spin(lambda: fl.conn.stats.rx_sig_rejected - n0 >= 10, 3.0, "refuse 10 spoofed ATTITUDEs")
            except Exception as e:                 # noqa: BLE001 - judged by the counters below
                fl.spin_error = repr(e)
            fl.refused_after_pick = fl.conn.stats.rx_sig_rejected - n0
    finally:
        if spoofer is not None:
            spoofer.stop()
        if relay is not None:
            relay.stop()
        veh.stop()
        fl.conn.close()
    return fl, picked_after_s


# A real-time flight on the wall clock: `realtime` (session 16's clean-clone pair, load 12-14: SET_MESSAGE_INTERVAL not acknowledged
# within 3 s).
@pytest.mark.realtime
def test_signed_vehicle_wins_over_an_unsigned_first_heartbeat(tmp_path):
    fl, _ = _connect(free_udp_port(), "--signing-key", KEY_HEX, tmp_path=tmp_path, spoof_first=True)
    assert fl.tel.picker.unsigned_first == SPOOF_SYSID               # the spoofer was heard first ...
    assert fl.vehicle.system == 1 and fl.tel.target_system == 1      # ... and not flown (it was, before)
    assert fl.tel.vehicle_signs


def test_unsigned_vehicle_still_flies_after_the_grace(tmp_path):
    fl, picked_after_s = _connect(free_udp_port(), tmp_path=tmp_path)
    assert fl.vehicle.system == 1 and not fl.tel.vehicle_signs
    assert picked_after_s >= UNSIGNED_GRACE_S                        # it waited for a signed HEARTBEAT first


def test_signing_vehicle_s_ids_in_unsigned_packets_are_refused(tmp_path):
    fl, _ = _connect(free_udp_port(), "--signing-key", KEY_HEX, tmp_path=tmp_path, attitude_as=1)
    assert fl.tel.vehicle_signs and fl.refused_after_pick >= 10, getattr(fl, "spin_error", None)
    # after the pick they never reached the telemetry checks (before: judged as the vehicle's)
    assert fl.tel.rejected == fl.rejected_at_pick, fl.tel.rejected_reasons
