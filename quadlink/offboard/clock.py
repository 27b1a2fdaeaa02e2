"""quadlink's control clock: the vehicle's time base estimated from telemetry, a fixed-rate tick schedule on it,
and the tick-rate watchdog (issue 14 item 3, issue 12 item 2).

Two ways to clock the controller:

* ``frames`` -- a lockstep vehicle (the bundled sim_vehicle with --lockstep) stops its clock until it gets a
  setpoint, so its telemetry frame *is* the clock: one tick per frame, at the frame's time (loop.py).
* ``wall``  -- every real autopilot (and the bundled vehicle in real time or at a speed-up): the vehicle's
  clock runs on its own. `VehicleClock` estimates it from the arrivals of the telemetry samples,

      t_vehicle(w) = F * w + c

  with F the vehicle-time / wall-time ratio (1 for a real vehicle, the speed-up for a simulator) and c the
  *least-delayed* offset seen recently (the upper envelope of t_sample - F * w_rx over a sliding window: a
  sample that waited in a queue, e.g. behind a stall of this process, has a smaller offset and does not pull
  the estimate). `TickSchedule` puts the ticks every 1/rate_hz of *vehicle* time, i.e. every
  1/(rate_hz * F) s of wall time; a tick that is late by more than one period is not made up (no catch-up:
  the next one is scheduled one period after the late one) and counted as missed.

`TickWatchdog` ends the flight when control cannot keep its rate: in each of `windows` consecutive windows of
`window_s` vehicle seconds fewer than `min_ratio` of the due ticks were made. A single stall (SIGSTOP of
quadlink for 0.6 s) touches at most two 0.5 s windows and is ridden through; a machine that cannot run the
loop lands the vehicle.
"""
from __future__ import annotations

import math
from array import array

# |F - 1| below this is taken as F = 1 exactly (a real vehicle's crystal vs ours: ppm; a simulator's speed-up
# is far away from 1)
UNIT_RATIO_TOL = 0.02
OFFSET_BLOCK_S = 0.25       # the offset envelope is kept as maxima of blocks of this much wall time ...
OFFSET_BLOCKS = 4           # ... over the last this many blocks (1 s: a vehicle clock that slips is followed)
STATS_MAX = 100_000          # scheduler figures are kept for this many ticks
RATIO_SPAN_S = 1.0          # the ratio is measured over spans of at least this much wall time
ARRIVAL_GAP_S = 0.2         # no arrival for this long (we were stopped, or the link was): the ratio span starts
SETTLE_S = 0.1              # over, on the first sample this long after the arrivals resumed (the queue is out)


class VehicleClock:
    """Vehicle time [s] as a function of our monotonic wall clock, from (t_sample, w_rx) pairs."""

    def __init__(self):
        self.ratio = 1.0
        self._blocks: list = []        # [(block start wall, max offset)]
        self._span0 = None             # (wall, t) at the start of the current ratio span
        self._last = None              # (wall, t) of the last observation
        self._settle_until = -math.inf   # no ratio span starts before this wall time (after an arrival gap)
        self.n = 0

    def observe(self, t_s: float, w_rx: float) -> None:
        if self._last is not None and t_s < self._last[1] - 1.0:
            self.__init__()  # type: ignore[misc]  # the vehicle's clock went back (reboot, sim reset): start over
        self.n += 1
        gap = self._last is not None and w_rx - self._last[0] > ARRIVAL_GAP_S
        self._last = (w_rx, t_s)
        # after a stall of this process the queue comes out with fresh wall stamps on old samples: a ratio span
        # from one of them measured F ~1.5 for the next second (the clock ran fast, the propagation horizon
        # grew to 0.6 s; issue 14 freezes). The span starts over once the queue is out.
        if gap:
            self._span0, self._settle_until = None, w_rx + SETTLE_S
        if w_rx < self._settle_until:
            pass
        elif self._span0 is None:
            self._span0 = (w_rx, t_s)
        elif w_rx - self._span0[0] >= RATIO_SPAN_S:
            dw, dt = w_rx - self._span0[0], t_s - self._span0[1]
            r = dt / dw if dw > 0 else 1.0
            if r > 0 and math.isfinite(r):
                r = 1.0 if abs(r - 1.0) < UNIT_RATIO_TOL else r
                if r != self.ratio:
                    self.ratio = r
                    self._blocks = []  # offsets were taken with the old ratio
            self._span0 = (w_rx, t_s)
        off = t_s - self.ratio * w_rx
        b = self._blocks
        if not b or w_rx - b[-1][0] >= OFFSET_BLOCK_S:
            b.append([w_rx, off])
            if len(b) > OFFSET_BLOCKS:
                del b[0]
        elif off > b[-1][1]:
            b[-1][1] = off

    @property
    def ready(self) -> bool:
        return bool(self._blocks)

    def offset(self) -> float:
        return max(o for _, o in self._blocks)

    def now(self, wall: float) -> float:
        """Vehicle time now (at the vehicle's estimator, i.e. without the one-way delay of its telemetry)."""
        if not self._blocks:
            return self._last[1] if self._last else 0.0
        return self.ratio * wall + self.offset()

    def wall_at(self, t_s: float) -> float:
        return (t_s - self.offset()) / self.ratio

    def excess_age(self, t_s: float, w_rx: float) -> float:
        """How much later than the least-delayed samples this one arrived [s of vehicle time] (a queue, a stall)."""
        if not self._blocks:
            return 0.0
        return self.now(w_rx) - t_s


ALIGN_LEAD_S = 0.0003      # ticks are pulled toward this long after a telemetry sample arrives [s wall] ...
ALIGN_GAIN = 0.1           # ... by this fraction of the phase error per sample ...
ALIGN_STEP_S = 0.00005     # ... and never more than this per tick (it shows in the jitter figure)


class TickSchedule:
    """Fixed-rate ticks on the vehicle's time base, no catch-up; jitter/latency statistics of the sends."""

    def __init__(self, rate_hz: float):
        self.period_s = 1.0 / rate_hz        # vehicle time
        self.next_wall = None
        self.missed = 0
        self.made = 0
        # figures of the first STATS_MAX ticks (~7 min at 250 Hz), as doubles: a long hold stays flat in memory
        self.intervals = array("d")          # wall seconds between consecutive tick starts
        self.lateness = array("d")           # wall seconds a tick started after its deadline
        self._last_start = None
        self.compute = array("d")            # wall seconds from a tick's start to its setpoint's send
        self._aligned_at = -1                # self.made when align() last moved the phase

    def period_wall(self, clock: VehicleClock) -> float:
        return self.period_s / clock.ratio

    def restart(self, wall: float) -> None:
        """Next tick at `wall` (at the first tick and after the vehicle's clock changed)."""
        self.next_wall = wall
        self._last_start = None

    def due_in(self, wall: float) -> float:
        return 0.0 if self.next_wall is None else self.next_wall - wall

    def align(self, rx_wall: float, clock: VehicleClock) -> None:
        """A telemetry sample completed at `rx_wall`: move the tick phase a little toward ALIGN_LEAD_S after the
        arrivals. The rate stays fixed (each tick still one period of vehicle time after the last, to within
        ALIGN_STEP_S), but a tick no longer tends to fall just *before* a sample arrives and act on one almost a
        period old: the sample's age at the tick (what the predictor has to bridge, and the loop's telemetry ->
        setpoint latency) drops from up to a period to about ALIGN_LEAD_S. With telemetry slower than the
        control rate (50 Hz against 250 Hz) the phase is the same modulo a period; at a rate that is not a
        multiple of it the nudges average out (each is bounded)."""
        if self.next_wall is None or self._aligned_at == self.made:
            return                                                 # one nudge per tick at most
        self._aligned_at = self.made
        pw = self.period_wall(clock)
        e = (self.next_wall - rx_wall - ALIGN_LEAD_S) % pw        # [0, pw): the wait after the lead
        if e > 0.5 * pw:
            e -= pw                                                # the tick comes before the arrival + lead
        self.next_wall -= max(-ALIGN_STEP_S, min(ALIGN_STEP_S, ALIGN_GAIN * e))

    def started(self, wall: float, clock: VehicleClock) -> None:
        """A tick started at `wall`: book it and schedule the next one (one period later; a tick late by more
        than a period is not made up)."""
        pw = self.period_wall(clock)
        if self.next_wall is None:
            self.next_wall = wall
        late = wall - self.next_wall
        if len(self.lateness) < STATS_MAX:
            self.lateness.append(late)
        if late > pw:
            n = int(late / pw)
            self.missed += n
            self.next_wall += (n + 1) * pw
        else:
            self.next_wall += pw
        if self._last_start is not None and len(self.intervals) < STATS_MAX:
            self.intervals.append(wall - self._last_start)
        self._last_start = wall
        self.made += 1

    def sent(self, wall: float) -> None:
        """The tick started last sent its setpoint at `wall`."""
        if self._last_start is not None and len(self.compute) < STATS_MAX:
            self.compute.append(wall - self._last_start)

    def as_dict(self, rate_hz: float) -> dict:
        d = {"ticks_made": self.made, "ticks_missed": self.missed}
        if self.intervals:
            import numpy as np
            iv = np.asarray(self.intervals)
            jit = np.abs(iv - np.median(iv))
            d.update(tick_interval_p50_us=float(np.median(iv) * 1e6), tick_jitter_p50_us=float(np.percentile(jit, 50) * 1e6),
                     tick_jitter_p99_us=float(np.percentile(jit, 99) * 1e6))
        if self.compute:
            import numpy as np
            co = np.asarray(self.compute)
            d.update(tick_compute_p50_us=float(np.percentile(co, 50) * 1e6),
                     tick_compute_p99_us=float(np.percentile(co, 99) * 1e6))
        if self.lateness:
            import numpy as np
            la = np.asarray(self.lateness)
            d.update(tick_late_p50_us=float(np.percentile(la, 50) * 1e6),
                     tick_late_p99_us=float(np.percentile(la, 99) * 1e6))
        return d


class TickWatchdog:
    """FlightAbort-worthy when the achieved tick rate stays below min_ratio of the nominal for `windows`
    consecutive windows of window_s vehicle seconds."""

    def __init__(self, rate_hz: float, *, min_ratio: float = 0.5, window_s: float = 0.5, windows: int = 3):
        if not 0.0 <= min_ratio <= 1.0:
            raise ValueError(f"min_ratio must be in 0..1, got {min_ratio!r}")
        self.rate_hz, self.min_ratio, self.window_s, self.windows = rate_hz, min_ratio, window_s, windows
        self.w0 = None
        self.count = 0
        self.bad_run = 0
        self.worst_ratio = 1.0

    def reset(self) -> None:
        self.w0, self.count, self.bad_run = None, 0, 0

    def tick(self, t_vehicle: float) -> str | None:
        """Book one tick made at vehicle time t; returns the reason to land, or None."""
        if self.w0 is None:
            self.w0 = t_vehicle
        self.count += 1
        return self.check(t_vehicle)

    def check(self, t_vehicle: float) -> str | None:
        if self.w0 is None or self.min_ratio <= 0.0:
            return None
        span = t_vehicle - self.w0
        if span < self.window_s:
            return None
        n_windows = int(span / self.window_s)
        ratio = self.count / (span * self.rate_hz)
        self.worst_ratio = min(self.worst_ratio, ratio)
        self.bad_run = self.bad_run + n_windows if ratio < self.min_ratio else 0
        self.w0, self.count = t_vehicle, 0
        if self.bad_run >= self.windows:
            return (f"control cannot keep its rate: {ratio * self.rate_hz:.0f} of {self.rate_hz:g} ticks/s for "
                    f"{self.bad_run * self.window_s:g} s (tick-rate watchdog, limit {self.min_ratio:.0%})")
        return None
