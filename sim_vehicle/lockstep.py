"""Lockstep: simulated time advances only when the offboard controller answers a telemetry frame.

Protocol (also in docs/sim_vehicle.md):
 1. At simulated time t the vehicle sends, on every link, the streams due at t (HEARTBEAT at 1 Hz *simulated*,
    the other streams at their intervals) and then the lockstep frame
        ATTITUDE, ACTUATOR_OUTPUT_STATUS, LOCAL_POSITION_NED      (LOCAL_POSITION_NED last = end of frame)
    all stamped t (time_boot_ms = t / 1000; time_usec = t).
 2. The controller answers with one setpoint (SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED or
    SET_ACTUATOR_CONTROL_TARGET) addressed to the vehicle (target_system 0 or ours).
 3. Each such setpoint message is first handled (accepted or rejected, in any mode - in onboard modes such as
    TAKEOFF/LAND it is only a clock tick), then the vehicle runs one control period (1/--rate-hz, i.e.
    round(1000 / rate_hz) physics steps at 1 kHz) and goes to 1 with t + period.
    Commands, parameter requests, heartbeats etc. are handled at the current t and never advance time; nor
    does a setpoint dropped because another sender is in control (the takeover rule, docs/sim_vehicle.md).
 4. No deadlock: before the first setpoint, time stays at 0 and the vehicle re-sends HEARTBEAT + frame every
    second of wall time (so a controller can find it). Once setpoints have started, if none arrives for
    --lockstep-timeout seconds of wall time (default 1 s: the controller died or paused), the vehicle free-runs
    in real time (so its failsafes, e.g. COM_OF_LOSS_T, still fire) until setpoints resume.
Determinism: with a controller whose setpoints depend only on the frames, two runs produce identical state
logs (--log) and identical simulated-time telemetry, because UDP on loopback delivers the one outstanding
message per step and nothing else advances time. The wall-clock resends of step 4 are the only exception.
"""
from __future__ import annotations

import time

FRAME = ("ATTITUDE", "ACTUATOR_OUTPUT_STATUS", "LOCAL_POSITION_NED")


class Lockstep:
    def __init__(self, vehicle, timeout_s: float = 1.0):
        self.v = vehicle
        self.timeout_s = timeout_s
        self.started = False
        self.last_setpoint_wall = 0.0
        self.steps = 0
        self.free_run_periods = 0
        vehicle.on_setpoint_message = self._on_setpoint

    def send_frame(self) -> None:
        self.v.send_due(always=FRAME, skip_due=FRAME)

    def _on_setpoint(self) -> None:
        self.started = True
        self.last_setpoint_wall = time.monotonic()
        v = self.v
        v.advance_period()
        self.steps += 1
        self.send_frame()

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
            if now - self.last_setpoint_wall < self.timeout_s:
                next_free = None
                continue
            # the controller went quiet: free-run in real time so failsafes can act
            period = v.period_us * 1e-6
            if next_free is None:
                next_free = now
                v.log("lockstep: no setpoint for %.1f s wall, free-running" % self.timeout_s)
            n = 0
            while now >= next_free and n < 50:
                v.advance_period()
                v.send_due()
                self.free_run_periods += 1
                next_free += period
                n += 1
            if now - last_resend >= 1.0:
                v.send_heartbeat()
                last_resend = now
