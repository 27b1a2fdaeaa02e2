"""Link guard of `quadlink fly`: fail safe when the link is too slow to fly on, or the flight diverges.

(Added for issue 5, "impaired links": docs/reliability.md has the measured loss x delay grid behind the
defaults.) Two checks, both ending the flight with a FlightAbort, so the usual abort path runs: stop streaming,
ask the vehicle to land, exit non-zero with the reason; if even that request is lost the vehicle's own
offboard-loss failsafe (COM_OF_LOSS_T / GUID_TIMEOUT) holds it.

- Round trip: a TIMESYNC request (tc1 = 0, ts1 = our monotonic ns) every `probe_s`; PX4, ArduPilot and the
  bundled sim_vehicle answer with ts1 mirrored (ML-DOC timesync.md, reference §4.2), so now - ts1 is the round
  trip through every queue on the way (radio, router, relay). The median of the last `window` replies above
  `max_rtt_s` aborts. A vehicle that never answers leaves the check off (said once in the log). A lockstep
  vehicle (the bundled one, `--lockstep`) is probed and reported but not judged on it (loop.py): its clock waits
  for our answers, so a slow round trip in wall time delays nothing it flies (the demo aborted at 164 ms once, in
  two CI clones side by side at load ~15).
  Default 0.15 s: the position loop converged up to 50 ms each way (0.1 s round trip, any loss up to 30 %),
  oscillated +-1.0-1.5 m at 100 ms each way, and without the guard diverged at 300 ms each way (grid in
  docs/reliability.md).
- Envelope (while flying the step or holding): farther from the target than the start was plus `margin_m`,
  or tilted beyond `max_tilt_rad`, is divergence, not a transient: abort.
"""
from __future__ import annotations

import math
from collections import deque

from quadlink.link import mavlink
from quadlink.core.model import PHI, THETA, X, Y, Z
from quadlink.sim.monitor import FLIGHT, Envelope, Monitor

MSG_TIMESYNC = mavlink.MAVLINK_MSG_ID_TIMESYNC


class LinkGuard:
    def __init__(self, conn, target_system: int, target_component: int = 1, *, max_rtt_s: float = 0.15,
                 probe_s: float = 0.25, window: int = 5, margin_m: float = FLIGHT.margin_m, max_tilt_rad: float = FLIGHT.max_tilt_rad,
                 say=None):
        self.conn = conn
        self.target = (target_system, target_component)
        self.max_rtt_s = max_rtt_s
        self.probe_s = probe_s
        self.margin_m = margin_m
        self.max_tilt_rad = max_tilt_rad
        self.envelope = Envelope(max_tilt_rad, 1.0, margin_m)     # monitor.FLIGHT with the defaults
        self._monitor = None
        self.say = say or (lambda text: None)
        self.rtts: deque = deque(maxlen=window)
        self.pending: dict = {}           # ts1 (ns) -> sent (s)
        self.next_probe = 0.0
        self.probes = 0
        self.replies = 0
        self.max_rtt_seen = 0.0
        self._silent_noted = False

    # ------------------------------------------------------------------ round trip
    def service(self, now: float) -> None:
        if now < self.next_probe:
            return
        self.next_probe = now + self.probe_s
        ts1 = int(now * 1e9)
        self.pending[ts1] = now
        if len(self.pending) > 64:                     # lost probes: forget the oldest
            for k in sorted(self.pending)[:32]:
                del self.pending[k]
        self.conn.send(self.conn.mav.timesync_encode(0, ts1))
        self.probes += 1
        if self.probes == 10 and self.replies == 0 and not self._silent_noted:
            self._silent_noted = True
            self.say("link guard: no TIMESYNC replies from the vehicle; round-trip check off")

    def handle(self, m, now: float) -> None:
        h = m._header
        if h.msgId != MSG_TIMESYNC or (h.srcSystem, h.srcComponent) != self.target or m.tc1 == 0:
            return
        sent = self.pending.pop(m.ts1, None)
        if sent is None:
            return
        rtt = now - sent
        self.replies += 1
        self.rtts.append(rtt)
        self.max_rtt_seen = max(self.max_rtt_seen, rtt)

    @property
    def rtt_s(self):
        """Median of the recent round trips, None before 3 replies (sorted once per reply, not per loop pass)."""
        key = (self.replies, len(self.rtts))
        if key != self._rtt_key:
            self._rtt_key = key
            self._rtt = sorted(self.rtts)[len(self.rtts) // 2] if len(self.rtts) >= 3 else None
        return self._rtt

    _rtt_key = None
    _rtt = None

    def link_problem(self) -> str | None:
        r = self.rtt_s
        if r is not None and r > self.max_rtt_s:
            return (f"link too slow to fly on: round trip {r * 1e3:.0f} ms (median of the last {len(self.rtts)} "
                    f"TIMESYNC) > {self.max_rtt_s * 1e3:.0f} ms (--max-rtt-ms)")
        return None

    # ------------------------------------------------------------------ envelope
    def divergence(self, state, start_xyz, target_xyz) -> str | None:
        """The one divergence definition (quadlink.sim.monitor), with the flight envelope: margin_m and
        max_tilt_rad (defaults: monitor.FLIGHT)."""
        env = self.envelope
        mon = self._monitor
        if mon is None or mon.target != tuple(target_xyz) or mon.start != tuple(start_xyz):
            mon = self._monitor = Monitor(env, start_xyz, target_xyz)
        if mon.ok(state):
            return None
        d = math.dist((state[X], state[Y], state[Z]), target_xyz)
        if d * d > mon.err_max2 or not math.isfinite(d):
            return f"diverging: {d:.1f} m from the target, which was {mon.d0:.1f} m away at the start"
        tilt = max(abs(state[PHI]), abs(state[THETA]))
        return f"diverging: tilt {math.degrees(tilt):.0f} deg > {math.degrees(env.max_tilt_rad):.0f} deg"

    def as_dict(self) -> dict:
        r = self.rtt_s
        return {"timesync_probes": self.probes, "timesync_replies": self.replies,
                "rtt_median_ms": None if r is None else round(r * 1e3, 2),
                "rtt_max_ms": round(self.max_rtt_seen * 1e3, 2)}
