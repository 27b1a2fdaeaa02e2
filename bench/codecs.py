"""Per-message cost of the precompiled hot-message codecs (quadlink.link.codecs) against pymavlink, side by side.

    python bench/codecs.py [--n 20000]

For ATTITUDE, ACTUATOR_OUTPUT_STATUS and LOCAL_POSITION_NED (the lockstep frame) and SET_ACTUATOR_CONTROL_TARGET
(the actuator setpoint): pack (pymavlink `msg.pack(mav)` vs `Codec.pack`) and decode (`MAVLink.decode` vs
`Codec.decode`) in microseconds per message, measured in this run. Figures are printed, never asserted.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadlink.link import mavlink  # noqa: E402
from quadlink.link.codecs import CODEC_BY_CLASS  # noqa: E402


def per_call_us(fn, n: int) -> float:
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="calls per figure")
    args = ap.parse_args(argv)
    m = mavlink.MAVLink(None, 1, 1)
    msgs = (m.attitude_encode(1234, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03),
            m.actuator_output_status_encode(12345678, 4, [500.0 + i for i in range(4)] + [0.0] * 28),
            m.local_position_ned_encode(1234, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3),
            m.set_actuator_control_target_encode(1234000, 0, 1, 1, [0.1, 0.2, 0.3, 0.6, 0, 0, 0, 0]))
    print(f"codec bench: load average {os.getloadavg()[0]:.2f}, {args.n} calls per figure")
    for msg in msgs:
        c = CODEC_BY_CLASS[type(msg)]
        frame = bytes(msg.pack(m))
        par = mavlink.MAVLink(None, 2, 1)
        pp = per_call_us(lambda: msg.pack(m), args.n)
        pc = per_call_us(lambda: c.pack(msg, 1, 1, 1), args.n)
        dp = per_call_us(lambda: par.decode(bytearray(frame)), args.n)
        dc = per_call_us(lambda: c.decode(bytearray(frame)), args.n)
        print(f"  {msg.get_type():28s} pack {pp:6.2f} -> {pc:5.2f} us ({pp / pc:.1f}x), "
              f"decode {dp:6.2f} -> {dc:5.2f} us ({dp / dc:.1f}x)")
    # one lockstep frame datagram as quadlink receives it: pymavlink's parser vs parse_datagram (codecs)
    from quadlink.link.parser import LinkStats, new_parser, parse_datagram
    data = b"".join(bytes(x.pack(m)) for x in (
        m.attitude_quaternion_encode(1, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3, [0.0] * 4), msgs[0], msgs[1], msgs[2]))
    pm = mavlink.MAVLink(None, 2, 1)
    pm.robust_parsing = True
    par, st = new_parser(2, 1, None), LinkStats()
    a = per_call_us(lambda: pm.parse_buffer(data), args.n)
    b = per_call_us(lambda: parse_datagram(par, data, [], st, None, ("127.0.0.1", 1)), args.n)
    print(f"  one frame datagram ({len(data)} bytes, 4 messages): pymavlink parse_buffer {a:.2f} us, "
          f"parse_datagram {b:.2f} us ({a / b:.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
