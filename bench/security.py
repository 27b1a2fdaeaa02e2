"""Figures of docs/reliability.md §8 (issue 11): what hostile and faulty peers do to sim-vehicle now.

    .venv/bin/python bench/security.py [--only NAME ...]

1. timestamps: the vehicle's outgoing signing timestamp minus the clock after 3 s up (the old +1-per-packet rule
   fell ~1 s behind per second up);
2. radio:      24 unsigned RADIO_STATUS senders (~300/s) at a signing vehicle's udpin link: datagrams they got
   back, and the keyed GCS's ATTITUDE rate in vehicle time during the flood;
3. tcp:        4 TCP clients that never read + 1 that reads 2 KB per 0.1 s, one of them raising 8 streams to
   1 kHz: the largest wall gap of the vehicle's UDP telemetry, when each slow client was dropped, bytes a
   well-behaved TCP client got;
4. cap:        200 idle TCP clients connect to a tcpin link: how many stay connected, and the vehicle's CPU
   (of one core) over 5 s with them against 5 s before they came;
5. lockstep:   a controller frozen 1.6 s (not reading) then answering every queued frame: frames still in
   flight when it holds its answer afterwards (one = the protocol; the old rule kept the backlog).
Real processes over 127.0.0.1; printed, nothing asserted (the tests assert the behaviour: tests/test_security_*.py).
"""
from __future__ import annotations

import argparse
import os
import re
import socket
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink.cli import procs  # noqa: E402
from quadlink.link import MavConnection, mavlink as ml, signing_timestamp_now  # noqa: E402

KEY_HEX = "5e1f0c9a7b3d2e4f60718293a4b5c6d7e8f90a1b2c3d4e5f60718293a4b5c6d7"
KEY = bytes.fromhex(KEY_HEX)


def _port(kind=socket.SOCK_DGRAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _vehicle(*args, log=None):
    return procs.start([sys.executable, "-m", "sim_vehicle", *map(str, args)], log)


def timestamps() -> None:
    port = _port()
    rx = MavConnection(f"udpin:127.0.0.1:{port}", 255, 190)
    rx.setup_signing(KEY, link_id=7)
    v = _vehicle("--quiet", "--signing-key", KEY_HEX, "--out", f"udpout:127.0.0.1:{port}")
    try:
        rx.wait_message("HEARTBEAT", 20)
        t_end = time.monotonic() + 3.0
        last = None
        while time.monotonic() < t_end:
            for m in rx.poll(0.05):
                last = m
        off = (int.from_bytes(bytes(last.get_msgbuf()[-12:-6]), "little") - signing_timestamp_now()) / 1e5
        print(f"timestamps: after 3 s up the vehicle signs {off * 1e3:+.1f} ms from the clock "
              f"({rx.stats.rx_packets} packets received, all signed)")
    finally:
        procs.stop(v)
        rx.close()


def radio() -> None:
    port = _port()
    v = _vehicle("--quiet", "--signing-key", KEY_HEX, "--out", f"udpin:127.0.0.1:{port}")
    keyed = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)
    keyed.setup_signing(KEY, link_id=1)
    floods = [MavConnection(f"udpout:127.0.0.1:{port}", 200 + i, 68) for i in range(24)]
    hb = keyed.mav.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    try:
        keyed.send(hb)
        keyed.wait_message("ATTITUDE", 20)
        att, sent, next_hb = [], 0, 0.0
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end:
            for f in floods:
                f.send(f.mav.radio_status_encode(200, 190, 90, 10, 12, 0, 0))
                sent += 1
            if time.monotonic() >= next_hb:
                keyed.send(hb)
                next_hb = time.monotonic() + 1.0
            att += [m.time_boot_ms for m in keyed.poll(0.07) if m.get_type() == "ATTITUDE"]
        leaked = sum(f.stats.rx_datagrams + len(f.poll(0.0)) for f in floods)
        rate = (len(att) - 1) / ((att[-1] - att[0]) / 1000.0)
        print(f"radio: {sent} unsigned RADIO_STATUS from 24 ports in 5 s ({sent / 5:.0f}/s): the 24 senders got "
              f"{leaked} datagrams back; keyed GCS ATTITUDE {rate:.1f} per vehicle second")
    finally:
        procs.stop(v)
        keyed.close()
        for f in floods:
            f.close()


def tcp(duration_s: float = 10.0) -> None:
    tport, uport = _port(socket.SOCK_STREAM), _port()
    log = Path("out/bench_security_tcp.log")
    log.parent.mkdir(exist_ok=True)
    gcs = MavConnection(f"udpin:127.0.0.1:{uport}", 255, 190)
    v = _vehicle("--out", f"tcpin:127.0.0.1:{tport}", "--out", f"udpout:127.0.0.1:{uport}", log=log)
    socks = []
    try:
        gcs.wait_message("HEARTBEAT", 20)
        good = MavConnection(f"tcp:127.0.0.1:{tport}", 255, 191)
        for _ in range(5):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.connect(("127.0.0.1", tport))
            socks.append(s)
        mav = ml.MAVLink(None, 250, 1)
        for name in ("ATTITUDE", "LOCAL_POSITION_NED", "HIGHRES_IMU", "ACTUATOR_OUTPUT_STATUS", "ODOMETRY",
                     "ATTITUDE_QUATERNION", "SYS_STATUS", "EXTENDED_SYS_STATE"):
            socks[0].sendall(mav.command_long_encode(1, 1, ml.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                     getattr(ml, "MAVLINK_MSG_ID_" + name), 1000,
                                                     0, 0, 0, 0, 0).pack(mav))
        t0 = time.monotonic()
        arrivals = []
        nxt = 0.0
        while time.monotonic() - t0 < duration_s:
            arrivals += [time.monotonic() for m in gcs.poll(0.01) if m.get_type() == "ATTITUDE"]
            good.poll(0.0)
            if time.monotonic() >= nxt:
                nxt = time.monotonic() + 0.1
                try:                               # the slow reader: 2 KB per 0.1 s
                    socks[4].setblocking(False)
                    socks[4].recv(2048)
                except OSError:
                    pass
        gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
        rx = good.stats.rx_datagrams
        good.close()
    finally:
        for s in socks:
            s.close()
        procs.stop(v)
        gcs.close()
    m = re.search(r"tcp clients dropped (\d+) refused (\d+)", log.read_text())
    print(f"tcp: UDP telemetry max wall gap {max(gaps) * 1e3:.0f} ms over {duration_s:g} s ({len(arrivals)} ATTITUDE); "
          f"vehicle dropped {m.group(1) if m else '? (no counter)'} slow clients; the good TCP client got {rx} "
          f"reads")


def _cpu_s(pid: int) -> float:
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


def cap() -> None:
    tport = _port(socket.SOCK_STREAM)
    v = _vehicle("--quiet", "--out", f"tcpin:127.0.0.1:{tport}")
    socks = []
    try:
        time.sleep(3.0)

        def cpu_over(d):
            c0, t0 = _cpu_s(v.pid), time.monotonic()
            time.sleep(d)
            return 100.0 * (_cpu_s(v.pid) - c0) / (time.monotonic() - t0)
        idle = cpu_over(5.0)
        for _ in range(200):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.connect(("127.0.0.1", tport))
            s.setblocking(False)
            socks.append(s)
        time.sleep(1.0)
        busy = cpu_over(5.0)
        alive = 0
        for s in socks:
            try:
                alive += bool(s.recv(65536))
            except BlockingIOError:
                alive += 1                    # connected, nothing sent yet
            except OSError:
                pass
        print(f"cap: 200 idle TCP clients: {alive} still connected; vehicle CPU {idle:.0f} % before, {busy:.0f} % "
              f"with them (of one core)")
    finally:
        for s in socks:
            s.close()
        procs.stop(v)


def lockstep() -> None:
    port = _port()
    c = MavConnection(f"udpin:127.0.0.1:{port}", 245, 191)
    v = _vehicle("--quiet", "--lockstep", "--out", f"udpout:127.0.0.1:{port}")
    answered: set = set()

    def answer(ts):
        for t in sorted(ts - answered):
            answered.add(t)
            c.send(c.mav.set_position_target_local_ned_encode(t, 1, 1, 1, 0x09F8, 0, 0, -2.0, 0, 0, 0, 0, 0, 0, 0, 0))

    def pump(d):
        t_end = time.monotonic() + d
        while time.monotonic() < t_end:
            answer({m.time_boot_ms for m in c.poll(0.02) if m.get_type() == "LOCAL_POSITION_NED"})

    try:
        pump(3.0)
        time.sleep(1.6)
        pump(2.0)
        held = []
        for _ in range(3):
            t_end = time.monotonic() + 0.3
            new = set()
            while time.monotonic() < t_end:
                new |= {m.time_boot_ms for m in c.poll(0.02) if m.get_type() == "LOCAL_POSITION_NED"}
            held.append(len(new - answered))
            answer(new)
        print(f"lockstep: frames in flight after a 1.6 s controller freeze (3 holds of 0.3 s): {held}")
    finally:
        procs.stop(v)
        c.close()


ALL = {"timestamps": timestamps, "radio": radio, "tcp": tcp, "cap": cap, "lockstep": lockstep}

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=list(ALL), default=list(ALL))
    ap.add_argument("--tcp-s", type=float, default=10.0, help="duration of the tcp figure (default 10 s)")
    args = ap.parse_args()
    for name in args.only:
        ALL[name](args.tcp_s) if name == "tcp" else ALL[name]()
