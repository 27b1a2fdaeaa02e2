"""Real-time control loop timing of `quadlink fly` (issue 12 item 2): the fixed-rate scheduler against a vehicle
running in real time (the bundled vehicle, PX4 personality with its inner loop, not lockstep), 250 Hz.

Printed (never asserted), from the flight's own scheduler statistics (metrics.json "link"):
  jitter    |tick interval - its median| (tick = the moment the controller starts a tick), p50 / p99
  lateness  tick start - its deadline (sleep to SPIN_S before the deadline, then spin), p50 / p99
  compute   tick start -> setpoint sent (propagation, controller, encode, send), p50 / p99
  missed    ticks not made because the loop was late by more than a period (never caught up)
plus the load average, so quiet and loaded figures can be told apart.

    .venv/bin/python bench/rtloop.py [--hold 10] [--autopilot px4] [--output attitude] [--rt-priority 50]
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from testkit import flightmatrix as fm  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hold", type=float, default=10.0)
    p.add_argument("--autopilot", default="px4")
    p.add_argument("--output", default="attitude")
    p.add_argument("--step", default="3,-2,-4")
    p.add_argument("--rt-priority", type=int, default=0, help="quadlink fly --rt-priority (SCHED_FIFO)")
    a = p.parse_args(argv)
    load0 = os.getloadavg()[0]
    c = fm.Case(a.autopilot, a.output, a.step, "realtime", fly_args=("--hold", f"{a.hold:g}", "--rt-priority", str(a.rt_priority)))
    o = fm.run_case(c, fm.tmpdir("rtloop-"))
    link = (o.metrics or {}).get("link", {})
    load1 = os.getloadavg()[0]
    print(f"load average {load0:.1f} -> {load1:.1f}; exit {o.rc}; clock {link.get('control_clock')}")
    for k in ("ticks_made", "ticks_missed", "tick_interval_p50_us", "tick_jitter_p50_us", "tick_jitter_p99_us",
              "tick_late_p50_us", "tick_late_p99_us", "tick_compute_p50_us", "tick_compute_p99_us"):
        v = link.get(k)
        print(f"  {k:22s} {v:.0f}" if isinstance(v, float) else f"  {k:22s} {v}")
    return 0 if o.rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
