"""A hostile sender of *well-formed* telemetry with a wrong clock: ATTITUDE + LOCAL_POSITION_NED pairs carrying the
vehicle's own ids (unsigned), plausible values, and a time_boot_ms no vehicle would send next -- far ahead of its
clock (2**32 - 1 ms, 49.7 days) or back to a time that is not a reboot. testkit.fuzz does not make these: its
telemetry with the vehicle's ids has invalid *values*, refused before the time is looked at.

    python -m testkit.fuzz_clock --target 127.0.0.1:PORT [--time-ms 4294967295,5000] [--count 40] [--rate 50]
        [--source 1:1] [--position N E D] [--statustext TEXT]

Each of --count rounds sends one pair per listed time (cycling the list), at no more than --rate rounds/s, then
prints one line `fuzz_clock: report {json}` (sent pairs, duration) and exits 0. With --statustext, each round also
sends a STATUSTEXT with the vehicle's ids (TEXT may carry escapes: "\x1b[2J" is ESC [ 2 J, a terminal clear): what
the receiver prints of it must be neither a control sequence nor one line per datagram.
"""
from __future__ import annotations

import argparse
import json
import socket
import sys
import time

from quadlink.link import mavlink

MAX_TIME_MS = 2 ** 32 - 1


def _times(text: str) -> list:
    out = []
    for part in text.split(","):
        v = int(part)
        if not 0 <= v <= MAX_TIME_MS:
            raise argparse.ArgumentTypeError(f"--time-ms {v}: must be in 0..{MAX_TIME_MS}")
        out.append(v)
    return out


def _ids(text: str) -> tuple:
    a, b = (int(x) for x in text.split(":"))
    if not (1 <= a <= 255 and 0 <= b <= 255):
        raise argparse.ArgumentTypeError(f"--source {text}: SYS 1..255, COMP 0..255")
    return a, b


def pair(mav, t_ms: int, pos_ned) -> list:
    """The two datagrams of one spoofed sample (level attitude at rest, position pos_ned, stamped t_ms)."""
    att = mav.attitude_encode(t_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    lpn = mav.local_position_ned_encode(t_ms, pos_ned[0], pos_ned[1], pos_ned[2], 0.0, 0.0, 0.0)
    return [att.pack(mav), lpn.pack(mav)]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m testkit.fuzz_clock", description=__doc__.split("\n\n")[0])
    p.add_argument("--target", required=True, metavar="HOST:PORT")
    p.add_argument("--time-ms", type=_times, default=[MAX_TIME_MS], help="comma list of time_boot_ms to send")
    p.add_argument("--count", type=int, default=40)
    p.add_argument("--rate", type=float, default=50.0, help="rounds per second, at most")
    p.add_argument("--source", type=_ids, default=(1, 1), help="SYS:COMP the packets claim (the vehicle's)")
    p.add_argument("--position", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("N", "E", "D"))
    p.add_argument("--statustext", default=None, metavar="TEXT", help="also one STATUSTEXT per round")
    a = p.parse_args(argv)
    if a.count < 0 or not 0 < a.rate <= 10_000:
        p.error("--count must be >= 0 and --rate in (0, 10000]")
    host, port = a.target.rsplit(":", 1)
    mav = mavlink.MAVLink(None, a.source[0], a.source[1])
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    text = None if a.statustext is None else a.statustext.encode("ascii").decode("unicode_escape").encode("latin-1")
    sent, t0 = 0, time.monotonic()
    try:
        for i in range(a.count):
            due = t0 + i / a.rate
            d = due - time.monotonic()
            if d > 0:
                time.sleep(d)
            dgs = pair(mav, a.time_ms[i % len(a.time_ms)], a.position)
            if text is not None:
                dgs.append(mav.statustext_encode(2, text[:50]).pack(mav))
            for dg in dgs:
                s.sendto(dg, (host, int(port)))
            sent += 1
    finally:
        s.close()
    sys.stdout.write("fuzz_clock: report " + json.dumps({"sent": sent, "times_ms": a.time_ms,
                                                         "duration_s": round(time.monotonic() - t0, 3)}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
