"""The real-time loop: simulated time = speed-up x wall time (speed-up 0: as fast as possible).

Each round: run every control period that is due (at most 50 in a burst; beyond that simulated time slips
rather than bursting), send the streams due, then wait for input until the next period is due. At speed-ups
below 1 a HEARTBEAT also goes out every wall second (clients time out on wall time). The CPU load shown in
SYS_STATUS is measured here.
"""
from __future__ import annotations

import time


def run_realtime(v) -> None:
    speedup = v.cfg.speedup
    period_wall = v.period_us * 1e-6 / speedup if speedup > 0 else 0.0
    next_tick = time.monotonic()
    last_hb_wall = 0.0
    cpu0, wall0 = time.process_time(), time.monotonic()
    while not v.stop_requested:
        now = time.monotonic()
        n = 0
        while (period_wall == 0.0 or now >= next_tick) and n < 50:
            v.advance_period()
            v.send_due()
            next_tick += period_wall
            n += 1
            if period_wall == 0.0 and n >= 10:
                break
        if n >= 50:
            next_tick = now            # cannot keep up: let simulated time slip rather than burst
        if now - last_hb_wall >= 1.0:  # at least 1 Hz wall clock, whatever the speed-up
            if speedup < 1.0:
                v.send_heartbeat()
            last_hb_wall = now
            cpu1 = time.process_time()
            v.load_permille = min(1000, int(1000 * (cpu1 - cpu0) / max(now - wall0, 1e-6)))
            cpu0, wall0 = cpu1, now
        v.poll_links(max(0.0, next_tick - time.monotonic()) if period_wall else 0.0)
