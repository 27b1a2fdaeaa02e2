"""TCP peers of sim_vehicle that connect and send nothing, send garbage, or close half-way through a frame (real
sim-vehicle process, real TCP on 127.0.0.1): they cannot lock a ground station out of the vehicle's tcpin link, nor
disturb another client's stream. Before: eight such connections took every slot (--max-tcp-clients 8) for good,
and a GCS connecting after them was accepted and closed at once, counted only as `refused`."""
from __future__ import annotations

import socket
import threading
import time

import pytest

from conftest import free_tcp_port
from faultkit import VehicleProc
from quadlink.link import mavlink as ml
from quadlink.link.tcp import TCP_SILENT_S
from test_security_vehicle import extra

pytestmark = pytest.mark.process


class Reader(threading.Thread):
    """A TCP client that reads everything (so it is never dropped as a slow reader) and sends what it is given."""

    def __init__(self, port: int, send: bytes = b"", close_after_send: bool = False):
        super().__init__(daemon=True)
        self.s = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.rx = 0
        self.closed_by_peer = False
        self._halt = threading.Event()
        if send:
            self.s.sendall(send)
        if close_after_send:
            self.s.close()
            self._halt.set()
        self.start()

    def run(self):
        if self._halt.is_set():         # closed right after sending (close_after_send): nothing to read
            return
        self.s.settimeout(0.2)
        while not self._halt.is_set():
            try:
                b = self.s.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                break
            if not b:
                self.closed_by_peer = True
                break
            self.rx += len(b)

    def stop(self):
        self._halt.set()
        self.join(2.0)
        try:
            self.s.close()
        except OSError:
            pass


def gcs_heartbeats(port: int, duration_s: float) -> tuple:
    """A ground station on TCP: HEARTBEAT at 1 Hz; returns (vehicle HEARTBEATs received, closed by the vehicle)."""
    mav = ml.MAVLink(None, 255, 190)
    parser = ml.MAVLink(None, 255, 190)
    parser.robust_parsing = True
    s = socket.create_connection(("127.0.0.1", port), timeout=5.0)
    s.settimeout(0.1)
    n, closed, t_end, next_hb = 0, False, time.monotonic() + duration_s, 0.0
    try:
        while time.monotonic() < t_end:
            if time.monotonic() >= next_hb:
                s.sendall(mav.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav))
                next_hb = time.monotonic() + 1.0
            try:
                b = s.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                closed = True
                break
            if not b:
                closed = True
                break
            for m in parser.parse_buffer(b) or ():
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                    n += 1
    finally:
        s.close()
    return n, closed


def test_silent_garbage_and_half_frame_clients_cannot_lock_a_gcs_out(tmp_path):
    tport = free_tcp_port()
    veh = VehicleProc(tmp_path, "--out", f"tcpin:127.0.0.1:{tport}")
    peers = []
    try:
        veh.wait_started()
        mav = ml.MAVLink(None, 250, 1)
        frame = mav.command_long_encode(1, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)
        peers.append(Reader(tport, bytes(range(256)) * 64))           # 16 KB of garbage, then silence
        peers.append(Reader(tport, b"\xfd" * 4000))                   # start-of-frame bytes only
        peers.append(Reader(tport, frame[: len(frame) // 2]))          # half an ARM frame, then nothing more
        peers += [Reader(tport) for _ in range(5)]                     # connect and send nothing (8 = the cap)
        Reader(tport, frame[:7], close_after_send=True)                # half a header, then close (a 9th: refused)
        time.sleep(0.5)
        n_early, closed_early = gcs_heartbeats(tport, 1.0)             # at the cap, nobody silent long enough yet
        time.sleep(TCP_SILENT_S)
        n, closed = gcs_heartbeats(tport, 3.0)                         # they have been silent > TCP_SILENT_S
    finally:
        for p in peers:
            p.stop()
        veh.stop()
    e = extra(veh)
    s = veh.summary()
    print(f"tcp peers: early GCS {n_early} heartbeats (closed {closed_early}); later GCS {n} heartbeats (closed "
          f"{closed}); {e}; {s}")
    assert closed_early and n_early == 0                 # the documented cap: refused while every slot is fresh
    assert not closed and n >= 2, (n, closed)            # before: closed at once, like the early one
    assert e["tcp_dropped"] >= 1 and e["tcp_refused"] >= 2
    assert s["handler_errors"] == 0 and s["rx_bad"] >= 1     # the garbage was parsed and counted, nothing crashed
    assert "Traceback" not in veh.text()
