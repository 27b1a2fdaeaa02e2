"""Is a telemetry time stamp the vehicle's clock? (docs/reliability.md §9: a spoofed time_boot_ms)

quadlink's time base is the vehicle's time_boot_ms (telemetry.py). Anyone who can send unsigned packets with the
vehicle's ids could move it: one ATTITUDE stamped 2**32 - 1 ms (49.7 days ahead) made the tick-rate watchdog see
"0 ticks for 4.29e6 s" (real time) or left the lockstep frame unanswered ("telemetry stale"); a sample a fraction
of a second ahead would still pull the scheduler's clock estimate (clock.py keeps the *largest* offset seen). The
gate judges each ATTITUDE time against the last accepted one (t0, received at wall w0, our monotonic clock):

* it *follows* the clock when  t0 < t <= t0 + max(RATIO_MARGIN * F * (w - w0) + SLACK_S, STEP_MARGIN * step)
  with F the vehicle/wall ratio measured on accepted samples over >= RATIO_SPAN_S (1 for a real vehicle, the
  speed-up of a simulator, whatever a lockstep vehicle makes of our answers) and `step` the largest step between
  the last STEP_WINDOW accepted samples (a lockstep frame, a 50 Hz stream). Until F is measured (the first
  second of telemetry, before arming) the bound is MAX_CLOCK_RATIO * (w - w0) + 1 s;
* anything else -- far ahead, or back -- is refused, counted, and becomes a *candidate* clock. It replaces the
  clock only once confirmed: CONFIRM_SAMPLES samples that follow the candidate and *no* sample on the old clock
  since the candidate appeared, over CONFIRM_AHEAD_S of wall time for a clock ahead (we could not read a stretch
  of telemetry: the old clock never comes back), over CONFIRM_BACK_S and with a HEARTBEAT from the vehicle
  meanwhile for a clock that went back (a reboot: time back to ~0; a simulator reset). A real reboot stops the old
  clock, a spoofer cannot: every genuine sample clears the candidate.

LOCAL_POSITION_NED is stamped on the same clock but may lag ATTITUDE (PX4: other uORB topics; its stream is
30-50 Hz): it must not go back, must lie within POSITION_LAG_S behind the accepted clock and no further ahead
than an ATTITUDE could (after a confirmed clock change it starts over).
"""
from __future__ import annotations

import math
from collections import deque

MAX_CLOCK_RATIO = 1000.0       # vehicle s per wall s before F is measured (the bundled lockstep runs ~25-100x)
RATIO_SPAN_S = 1.0             # F is measured over spans of this much wall time
RATIO_MARGIN = 2.0             # ... and allowed to be exceeded this much (a speed-up that changes, a loaded host)
SLACK_S = 0.05                 # plus this much vehicle time (arrival jitter; one arrival time for a whole batch)
STEP_MARGIN = 2.0              # a step up to this many times the largest recent one always follows
STEP_WINDOW = 64
CONFIRM_SAMPLES = 3
CONFIRM_AHEAD_S = 0.1
CONFIRM_BACK_S = 0.25
POSITION_LAG_S = 1.0

FOLLOWS, DUPLICATE, NEW_CLOCK = "follows", "duplicate", "new clock"


def follows(t0_ms: int, w0: float, t_ms: int, now: float) -> bool:
    """The loosest bound (no F measured): t0 < t <= t0 + MAX_CLOCK_RATIO * (now - w0) + 1 s."""
    return t0_ms < t_ms <= t0_ms + 1000.0 * (MAX_CLOCK_RATIO * max(0.0, now - w0) + 1.0)


class VehicleTimeGate:
    """Judges ATTITUDE / LOCAL_POSITION_NED time stamps (ms) against the vehicle clock seen so far."""

    def __init__(self):
        self.t_ms: int | None = None     # the last accepted ATTITUDE time
        self.wall = 0.0                  # when it arrived (our monotonic clock)
        self.ratio: float | None = None  # F, vehicle s per wall s, once measured
        self._span: tuple | None = None  # (wall, t_ms) at the start of the current ratio span
        self._steps: deque = deque(maxlen=STEP_WINDOW)
        self._cand: list | None = None   # [t_first_ms, t_last_ms, wall_first, wall_last, n]
        self._hb_wall = -math.inf
        self.new_clocks = 0              # confirmed clock changes (reboots, resets, a stretch we could not read)
        self.last_change: tuple | None = None    # (old ms, new ms) of the last confirmed change

    def heartbeat(self, now: float) -> None:
        self._hb_wall = now

    def ahead_limit_ms(self, now: float) -> float:
        """How far past the last accepted time the next one may be, now."""
        dw = max(0.0, now - self.wall)
        if self.ratio is None:
            return 1000.0 * (MAX_CLOCK_RATIO * dw + 1.0)
        lim = 1000.0 * (RATIO_MARGIN * self.ratio * dw + SLACK_S)
        return max(lim, STEP_MARGIN * max(self._steps)) if self._steps else lim

    def _accept(self, t_ms: int, now: float) -> None:
        if self.t_ms is not None:
            self._steps.append(t_ms - self.t_ms)
        self.t_ms, self.wall, self._cand = t_ms, now, None
        sp = self._span
        if sp is None:
            self._span = (now, t_ms)
        elif now - sp[0] >= RATIO_SPAN_S:
            self.ratio = min(MAX_CLOCK_RATIO, (t_ms - sp[1]) * 1e-3 / (now - sp[0]))
            self._span = (now, t_ms)

    def judge(self, t_ms: int, now: float) -> str:
        """FOLLOWS / DUPLICATE / NEW_CLOCK (all three: take it or drop it as today), else the refusal's reason."""
        t0 = self.t_ms
        if t0 is None or t0 < t_ms <= t0 + self.ahead_limit_ms(now):
            self._accept(t_ms, now)
            return FOLLOWS
        if t_ms == t0:
            return DUPLICATE
        c = self._cand
        if c is not None and (t_ms == c[1] or follows(c[1], c[3], t_ms, now)):
            c[1], c[3], c[4] = t_ms, now, c[4] + 1
        else:
            c = self._cand = [t_ms, t_ms, now, now, 1]
        ahead = c[0] > t0
        if c[4] >= CONFIRM_SAMPLES and (now - c[2] >= CONFIRM_AHEAD_S if ahead else
                                        now - c[2] >= CONFIRM_BACK_S and self._hb_wall >= c[2]):
            self.last_change = (t0, t_ms)
            self.new_clocks += 1
            self.t_ms, self.wall, self._cand, self._span = t_ms, now, None, None
            self._steps.clear()
            return NEW_CLOCK
        return "time_boot_ms jumps ahead" if t_ms > t0 else "time_boot_ms goes back"

    def position_ok(self, t_ms: int, now: float, last_ms: int) -> bool:
        """A LOCAL_POSITION_NED time on the accepted clock: not before the last accepted position (last_ms; -1:
        none yet on this clock), lagging the ATTITUDE clock by up to POSITION_LAG_S, not further ahead than an
        ATTITUDE could be."""
        t0 = self.t_ms
        if t0 is None:
            return True
        return max(last_ms, t0 - 1000.0 * POSITION_LAG_S) <= t_ms <= t0 + self.ahead_limit_ms(now)
