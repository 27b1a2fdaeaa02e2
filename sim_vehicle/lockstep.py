"""Lockstep: simulated time advances only when the offboard controller answers the current telemetry frame.

Protocol (also in docs/sim_vehicle.md): exactly one frame is in flight.
 1. At simulated time t the vehicle sends, on every link, the streams due at t (HEARTBEAT at 1 Hz *simulated*,
    the other streams at their intervals) and then, on the link the controller answers on (on every link before
    the first answer and while free-running), the lockstep frame
        ATTITUDE, ACTUATOR_OUTPUT_STATUS, LOCAL_POSITION_NED      (LOCAL_POSITION_NED last = end of frame)
    all stamped t (time_boot_ms = t / 1000; time_usec = t), in one datagram per link. The frame's id is its time_boot_ms (a control period
    is a whole number of 1 ms physics steps, so every frame has its own).
 2. The controller answers it with one setpoint (SET_ATTITUDE_TARGET or SET_POSITION_TARGET_LOCAL_NED with
    time_boot_ms = the frame's time_boot_ms, or SET_ACTUATOR_CONTROL_TARGET with time_usec = 1000 x that)
    addressed to the vehicle (target_system 0 or ours).
 3. Only the answer to the *current* frame counts: it is handled (accepted or rejected, in any mode - in onboard
    modes such as TAKEOFF/LAND it is only a clock tick), then the vehicle runs one control period (1/--rate-hz:
    round(1000 / rate_hz) physics steps at 1 kHz) and goes to 1 with t + period. A setpoint answering any other
    frame (late answers to older frames, an intruder's stream, a controller's backlog after a freeze) is not
    applied and does not advance time (counted `stale`), so a backlog can never build up: whatever arrives,
    at most one frame is outstanding. Commands, parameter requests, heartbeats etc. are handled at the current t
    and never advance time; nor does an answer dropped because another sender is in control (the takeover rule,
    docs/reliability.md).
 4. No deadlock: before the first answer, time stays at 0 and the vehicle re-sends HEARTBEAT + frame every
    second of wall time (so a controller can find it). Once answers have started, if none to the current frame
    arrives for --lockstep-timeout seconds of wall time (default 1 s: the controller died or paused), the
    vehicle free-runs in real time, sending a frame every period (so its failsafes, e.g. COM_OF_LOSS_T, still
    fire). A setpoint answering a frame sent within the last --lockstep-timeout (in vehicle time) ends the
    free run: that setpoint is applied, the vehicle re-sends its current frame and waits for its answer (1).
    Answers to older frames (a backlog) are ignored as in 3.
Determinism: with a controller whose setpoints depend only on the frames, two runs produce identical state
logs (--log) and identical simulated-time telemetry, because exactly one answer per frame advances time and
nothing else does. The wall-clock resends and free runs of step 4 are the only exception.
"""
from __future__ import annotations

import time

from sim_vehicle.telemetry import FRAME  # noqa: F401  (ATTITUDE, ACTUATOR_OUTPUT_STATUS, LOCAL_POSITION_NED)


def answered_frame_ms(m) -> int | None:
    """The frame (time_boot_ms) a setpoint message answers."""
    if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET":   # stamped time_usec (tested first: a missed getattr costs)
        return int(m.time_usec) // 1000
    t = getattr(m, "time_boot_ms", None)
    if t is not None:
        return int(t)
    t = getattr(m, "time_usec", None)
    return None if t is None else int(t) // 1000


class Lockstep:
    def __init__(self, vehicle, timeout_s: float = 1.0):
        self.v = vehicle
        self.timeout_s = timeout_s
        self.started = False
        self.free_running = False
        self.last_answer_wall = 0.0
        self.steps = 0
        self.stale = 0                 # setpoints that did not answer the current frame (not applied)
        self.free_run_periods = 0
        self.frame_link = None         # the link the current frame's answers come on (send_frame)
        self._tick = False
        self._resend = False
        vehicle.setpoint_gate = self._gate
        vehicle.on_setpoint_message = self._on_setpoint
        vehicle.poll_chunk = 1         # one datagram per read: poll_links stops at a step (Vehicle.step_done)

    @property
    def frame_ms(self) -> int:
        return self.v.t_us // 1000

    def send_frame(self) -> None:
        # while a controller answers, the frame goes only to its link; every other link (a GCS) gets its
        # streams at that link's rates (PX4 NORMAL: ATTITUDE 15 Hz, ...). Before the first answer and while
        # free-running, every link gets the frame (so a controller on any link can find the vehicle).
        only = self.frame_link if self.started and not self.free_running else None
        self.v.send_due(always=FRAME, skip_due=FRAME, only=only)

    def _gate(self, m) -> bool:
        """Before a setpoint for us is handled: apply it? (and does it advance time, see _on_setpoint)"""
        ms = answered_frame_ms(m)
        cur = self.frame_ms
        self._tick = ms == cur
        self._resend = False
        if self._tick:
            return True
        if self.free_running and ms is not None and cur - 1000.0 * self.timeout_s <= ms < cur:
            # the controller is back and answering recent frames: stop free-running, ask it for the current one
            self.free_running = False
            self.last_answer_wall = time.monotonic()
            self.frame_link = self.v.setpoint_link      # the re-sent frame goes where the answer came from
            self._resend = True
            self.v.log(f"lockstep: controller answering again (frame {ms} ms, now {cur} ms): lockstep resumes")
            return True
        self.stale += 1
        self.v.log(f"lockstep: setpoint for frame {ms} ms ignored, the current frame is {cur} ms "
                   f"[total {self.stale}]", key="lockstep-stale")
        return False

    def _on_setpoint(self) -> None:
        """After an applied setpoint (not dropped by the takeover rule)."""
        if self._resend:
            self._resend = False
            self.send_frame()
        if not self._tick:
            return
        self._tick = False
        self.started = True
        self.free_running = False
        self.frame_link = self.v.setpoint_link
        self.last_answer_wall = time.monotonic()
        v = self.v
        v.advance_period()
        self.steps += 1
        self.send_frame()
        v.step_done = True

    def run(self) -> None:
        v = self.v
        self.send_frame()
        last_resend = time.monotonic()
        next_free = None
        while not v.stop_requested:
            v.poll_links(0.05 if not self.started else 0.02)
            now = time.monotonic()
            if not self.started:
                if now - last_resend >= 1.0:
                    v.send_heartbeat()
                    self.send_frame()
                    last_resend = now
                continue
            if now - self.last_answer_wall < self.timeout_s:
                next_free = None
                continue
            # the controller went quiet: free-run in real time so failsafes can act
            period = v.period_us * 1e-6
            if not self.free_running:
                self.free_running = True
                next_free = now
                v.log("lockstep: no setpoint for %.1f s wall, free-running" % self.timeout_s)
            n = 0
            while now >= next_free and n < 50:
                v.advance_period()
                self.send_frame()
                self.free_run_periods += 1
                next_free += period
                n += 1
            if n >= 50:
                next_free = now
            if now - last_resend >= 1.0:
                v.send_heartbeat()
                last_resend = now
