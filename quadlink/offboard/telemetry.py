"""Telemetry: the vehicle's NED/FRD messages -> the paper's 12-state, with freshness and the vehicle clock.

Inputs (reference §4.2, both PX4 and ArduPilot stream them once asked with SET_MESSAGE_INTERVAL):
    ATTITUDE (30)             roll, pitch, yaw [rad] (NED, ZYX), rollspeed.. [rad/s] FRD, time_boot_ms
    LOCAL_POSITION_NED (32)   x, y, z [m], vx, vy, vz [m/s] NED, time_boot_ms
    HEARTBEAT (0)             mode, armed, system_status (component 1 only, reference §4.1)
    EXTENDED_SYS_STATE (245)  landed_state
The conversion to the paper frame happens in quadlink.core.frames (the single frame boundary) and nowhere else.

Time base: the vehicle's time_boot_ms, never our wall clock, so a flight is the same in real time, speed-up
and lockstep. A *sample* is one (attitude, position) pair. Vehicles that stamp both from one physics step
(our sim_vehicle; ArduPilot streams both from one EKF cycle at equal rates) give equal time_boot_ms: the
sample is complete when both have arrived. Where the two are stamped independently (PX4: different uORB
topics) the pair never matches; after a few such samples we stop waiting and pair each new ATTITUDE with the
latest position (`paired` becomes False). Freshness is measured on our monotonic clock: how long since a
message last *arrived*. A time stamp that is not the vehicle's clock (2**32 - 1 ms from a spoofer, a step back
while the clock goes on) is refused, counted and logged at most once a second; a reboot is taken once the old
clock has stopped (timegate.py).
"""
from __future__ import annotations

import logging
import math
import time

from quadlink.core.frames import paper_state_from_ned
from quadlink.core.model import N_STATE
from quadlink.link import mavlink
from quadlink.offboard import timegate
from quadlink.offboard.detect import VehiclePicker
from quadlink.offboard.timegate import DUPLICATE, FOLLOWS, NEW_CLOCK, VehicleTimeGate

_log = logging.getLogger("quadlink.offboard.telemetry")
REJECT_LOG_S = 1.0           # refused telemetry: at most one log line per this many seconds (wall)
TEXT_BURST, TEXT_PER_S = 20, 5.0   # vehicle STATUSTEXT log lines: a burst (a pre-flight report), then a rate

MSG_ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
MSG_LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
MSG_EXTENDED_SYS_STATE = mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT
MSG_AUTOPILOT_VERSION = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_ACTUATOR_OUTPUT_STATUS = mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS

LANDED_NAMES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}


class Heartbeat:
    __slots__ = ("type", "autopilot", "base_mode", "custom_mode", "system_status", "wall", "seq")

    def __init__(self, m, wall, seq=0):
        self.type, self.autopilot, self.base_mode = m.type, m.autopilot, m.base_mode
        self.custom_mode, self.system_status, self.wall = m.custom_mode, m.system_status, wall
        self.seq = seq                   # 1, 2, ... in the order handled (not wall time: see Flight._iterate)

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


class Telemetry:
    """Feed every received message to `handle`; call `take_sample()` after each poll batch."""

    PAIR_WAIT_S = 0.004          # how long a lone ATTITUDE waits for its LOCAL_POSITION_NED twin (wall)
    UNPAIRED_LIMIT = 5           # consecutive unmatched samples before we stop waiting (PX4-style streams)

    def __init__(self, clock=time.monotonic, on_text=None):
        self.clock = clock
        self.on_text = on_text
        self.target_system: int | None = None        # the autopilot we fly (sysid), chosen by heartbeat
        self.picker = VehiclePicker(prefer_signed=False)   # which HEARTBEAT picks it (flight.py: signed first)
        self.vehicle_signs = False                   # picked by a signed HEARTBEAT (flight.py then refuses unsigned)
        self.unsigned_dropped = 0                    # unsigned packets with its ids dropped here after such a pick
        self.target_component = 1
        self.heartbeat: Heartbeat | None = None
        self.n_heartbeats = 0
        self.pair_wait_s = self.PAIR_WAIT_S
        self.version = None                          # AUTOPILOT_VERSION message, when received
        self.landed_state: int | None = None
        self.n_landed_reports = 0                    # EXTENDED_SYS_STATEs handled (a landed state is only as fresh)
        self.state = [0.0] * N_STATE                 # paper frame, updated in place
        self.t_s = -1.0                              # vehicle time of `state` [s]
        self.n_samples = 0
        self.paired = True
        self._unpaired_run = 0
        self._paired_run = 0
        self._att = (0.0,) * 6
        self._pos = (0.0,) * 6
        self.att_ms = -1
        self.pos_ms = -1
        self._att_new = False
        self._att_new_wall = 0.0
        self._sample_ms = -1
        self.last_att_wall = 0.0
        self.last_pos_wall = 0.0
        self.last_rx_wall = 0.0
        self.rx_wall = 0.0                           # arrival time of the message that completed a sample
        self.time_resets = 0
        self.rejected = 0                            # ATTITUDE / LOCAL_POSITION_NED refused (not finite/implausible)
        self.rejected_reasons: dict = {}
        self._reject_logged = -math.inf              # wall time of the last "telemetry refused" log line
        self._unlogged = 0
        self.clock_gate = VehicleTimeGate()
        self.statustexts: list = []
        self._text_tokens, self._text_wall = float(TEXT_BURST), 0.0
        self.texts_not_shown = 0                     # STATUSTEXTs not logged since the last one logged
        self.texts_suppressed = 0                    # ... in all
        # bundled sim_vehicle only: ACTUATOR_OUTPUT_STATUS carries the rotor speeds [rad/s] of each lockstep
        # frame (docs/sim_vehicle.md); on real autopilots it carries normalized/PWM outputs, so it is unused
        self.rotor_speeds = False
        self.rotor = (0.0, 0.0, 0.0, 0.0)
        self.rotor_ms = -1

    # ------------------------------------------------------------------ input
    def handle(self, m, now: float) -> None:
        hdr = m._header
        mid = hdr.msgId
        if self.target_system is None:
            sysid = self.picker.offer(m, now)            # detect.VehiclePicker: signed vehicles first
            if sysid is None:
                return
            self.target_system = sysid
            self.vehicle_signs = self.picker.signed
            if not self.vehicle_signs and self.picker.prefer_signed:
                _log.warning("[fly] vehicle: system %d picked from an unsigned HEARTBEAT (no signed one within %g s):"
                             " it does not sign; quadlink signs, its packets are not checked (--require-signing "
                             "refuses an unsigned vehicle)", sysid, self.picker.grace_s)
        if hdr.srcSystem != self.target_system or hdr.srcComponent != self.target_component:
            return
        if self.vehicle_signs and not getattr(m, "_signed", False):
            # the link refuses unsigned input once a signed HEARTBEAT picked the vehicle (flight.py), but a packet
            # parsed in the same read as that HEARTBEAT was let through before the pick: it is not the vehicle
            self.unsigned_dropped += 1
            return
        self.last_rx_wall = now
        if mid == MSG_ATTITUDE:
            a0, a1, a2, b0, b1, b2 = r = (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
            # within the limits (every sample of a flight: NaN and inf fail these), else _bad_attitude says why
            if not (-MAX_ABS_ANGLE_RAD <= a0 <= MAX_ABS_ANGLE_RAD and -MAX_ABS_ANGLE_RAD <= a1 <= MAX_ABS_ANGLE_RAD
                    and -MAX_ABS_ANGLE_RAD <= a2 <= MAX_ABS_ANGLE_RAD and -MAX_ABS_RATE_RAD_S <= b0 <= MAX_ABS_RATE_RAD_S
                    and -MAX_ABS_RATE_RAD_S <= b1 <= MAX_ABS_RATE_RAD_S and -MAX_ABS_RATE_RAD_S <= b2 <= MAX_ABS_RATE_RAD_S):
                why = _bad_attitude(m)
                if why:
                    self._reject(why, now)
                    return
            t = m.time_boot_ms
            verdict = self.clock_gate.judge(t, now)      # a spoofed / implausible clock is refused (timegate.py)
            if verdict != FOLLOWS:
                if verdict == DUPLICATE:
                    return                               # duplicate (e.g. two routes)
                if verdict != NEW_CLOCK:
                    self._reject(f"ATTITUDE {verdict}", now, f"{t} ms against {self.att_ms} ms")
                    return
                self.time_resets += 1                    # vehicle rebooted / sim reset: accept the new clock
                self.pos_ms = -1                         # its positions start over too
                old_ms, _ = self.clock_gate.last_change
                _log.warning("[fly] vehicle clock changed from %.3f s to %.3f s (confirmed: the old clock stopped; "
                             "a reboot or reset): time base restarts", old_ms * 1e-3, t * 1e-3)
            self.att_ms = t
            self._att = r
            self.last_att_wall = now
            if not self._att_new:
                self._att_new_wall = now
            self._att_new = True
        elif mid == MSG_LOCAL_POSITION_NED:
            a0, a1, a2, b0, b1, b2 = r = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
            if not (-MAX_ABS_POS_M <= a0 <= MAX_ABS_POS_M and -MAX_ABS_POS_M <= a1 <= MAX_ABS_POS_M
                    and -MAX_ABS_POS_M <= a2 <= MAX_ABS_POS_M and -MAX_ABS_VEL_M_S <= b0 <= MAX_ABS_VEL_M_S
                    and -MAX_ABS_VEL_M_S <= b1 <= MAX_ABS_VEL_M_S and -MAX_ABS_VEL_M_S <= b2 <= MAX_ABS_VEL_M_S):
                why = _bad_position(m)
                if why:
                    self._reject(why, now)
                    return
            if not self.clock_gate.position_ok(m.time_boot_ms, now, self.pos_ms):
                self._reject("LOCAL_POSITION_NED time_boot_ms off the vehicle clock", now,
                             f"{m.time_boot_ms} ms against {self.att_ms} ms")
                return
            self.pos_ms = m.time_boot_ms
            self._pos = r
            self.last_pos_wall = now
        elif mid == MSG_ACTUATOR_OUTPUT_STATUS:
            if self.rotor_speeds and m.active >= 4:
                self.rotor = m.actuator[:4]
                self.rotor_ms = m.time_usec // 1000
        elif mid == MSG_HEARTBEAT:
            self.clock_gate.heartbeat(now)
            self.n_heartbeats += 1
            self.heartbeat = Heartbeat(m, now, self.n_heartbeats)
        elif mid == MSG_EXTENDED_SYS_STATE:
            self.landed_state = m.landed_state
            self.n_landed_reports += 1
        elif mid == MSG_AUTOPILOT_VERSION:
            self.version = m
        elif mid == MSG_STATUSTEXT:
            text = m.text if isinstance(m.text, str) else bytes(m.text).decode("ascii", "replace")
            # printed in our log: a sender's control characters (ESC [ 2 J clears a terminal) shown as escapes
            text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text.rstrip("\x00"))
            self.statustexts.append((m.severity, text))
            if len(self.statustexts) > 200:              # bounded: a hostile sender can make the vehicle talk
                del self.statustexts[:100]
            if self.on_text:
                # shown at most TEXT_BURST at once and TEXT_PER_S a second after that (a spoofer with the vehicle's
                # ids flooded our log with one line per datagram); the rest counted and the count shown
                self._text_tokens = min(TEXT_BURST, self._text_tokens + (now - self._text_wall) * TEXT_PER_S)
                self._text_wall = now
                if self._text_tokens >= 1.0:
                    self._text_tokens -= 1.0
                    n, self.texts_not_shown = self.texts_not_shown, 0
                    self.on_text(m.severity, text + (f" ({n} more vehicle messages not shown)" if n else ""))
                else:
                    self.texts_not_shown += 1
                    self.texts_suppressed += 1

    def would_take(self, m, now: float) -> bool:
        """Would `handle` take m's time stamp (from the vehicle, on its clock)? The lockstep loop skips a frame only
        for a newer one it will answer: a spoofed frame stamped 2**32 - 1 ms must not make it skip the real one."""
        hdr = m._header
        if hdr.srcSystem != self.target_system or hdr.srcComponent != self.target_component:
            return False
        gate = self.clock_gate      # the loose bound: a batch of queued frames shares one arrival time
        return gate.t_ms is None or timegate.follows(gate.t_ms, gate.wall, m.time_boot_ms, now)

    def _reject(self, why: str, now: float, detail: str = "") -> None:
        """Count a refused message; one log line per REJECT_LOG_S at most (the first at once), with the count."""
        self.rejected += 1
        self.rejected_reasons[why] = self.rejected_reasons.get(why, 0) + 1
        self._unlogged += 1
        if now - self._reject_logged >= REJECT_LOG_S:
            _log.warning("[fly] telemetry refused: %s%s (%d since the last such line, %d in all)", why,
                         f" ({detail})" if detail else "", self._unlogged, self.rejected)
            self._reject_logged, self._unlogged = now, 0

    def take_sample(self, now: float) -> bool:
        """True (once) when a new complete sample is in `state`/`t_s`; see the module docstring."""
        if not self._att_new or self.pos_ms < 0:
            return False
        if self.pos_ms == self.att_ms:
            self._unpaired_run = 0
            if not self.paired:
                self._paired_run += 1          # back to waiting only after a run of matches, not one coincidence
                if self._paired_run >= self.UNPAIRED_LIMIT:
                    self.paired = True
        elif self.paired and self.pos_ms < self.att_ms and now - self._att_new_wall < self.pair_wait_s:
            return False                                 # its position twin is probably in flight
        else:
            self._paired_run = 0
            self._unpaired_run += 1
            if self._unpaired_run >= self.UNPAIRED_LIMIT:
                self.paired = False
        self._att_new = False
        a, p = self._att, self._pos
        paper_state_from_ned((p[0], p[1], p[2]), (p[3], p[4], p[5]), (a[0], a[1], a[2]), (a[3], a[4], a[5]),
                             out=self.state)
        self.t_s = self.att_ms * 1e-3
        self.rx_wall = now
        self.n_samples += 1
        return True

    # ------------------------------------------------------------------ freshness
    def age_s(self, now: float) -> float:
        """Seconds since the older of the last ATTITUDE and LOCAL_POSITION_NED arrived (inf before both)."""
        if self.last_att_wall == 0.0 or self.last_pos_wall == 0.0:
            return float("inf")
        return now - min(self.last_att_wall, self.last_pos_wall)

    def has_fresh(self, now: float, limit_s: float) -> bool:
        return self.n_samples > 0 and self.age_s(now) <= limit_s

    @property
    def armed(self) -> bool:
        return self.heartbeat is not None and self.heartbeat.armed

    @property
    def landed_name(self) -> str:
        return LANDED_NAMES.get(self.landed_state, "UNKNOWN") if self.landed_state is not None else "UNKNOWN"


# The telemetry streams an autopilot sends on its offboard link that no part of a flight reads (PX4 ONBOARD:
# ~230 messages/s beside the lockstep frame, sim_vehicle too): the flight's link counts and logs them but does not
# decode them (MavConnection.skip_decode). HOME_POSITION, read before streaming, is not among them.
UNREAD_STREAMS = frozenset(getattr(mavlink, "MAVLINK_MSG_ID_" + n) for n in (
    "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "ODOMETRY", "HIGHRES_IMU", "VFR_HUD", "SERVO_OUTPUT_RAW",
    "ATTITUDE_TARGET", "GPS_RAW_INT", "SYS_STATUS", "BATTERY_STATUS"))


# Plausibility limits for telemetry from the vehicle (docs/reliability.md): a message outside them is refused
# whole (its timestamp too), counted in `Telemetry.rejected`, and the previous sample stays in use; if only
# refused messages arrive the staleness limit ends the flight. (Added for issue 5: hostile/bad input.)
MAX_ABS_ANGLE_RAD = 2 * math.pi
MAX_ABS_RATE_RAD_S = 50.0
MAX_ABS_POS_M = 1.0e6
MAX_ABS_VEL_M_S = 1.0e3


def _bad_sample(name, a, b, lim_a, lim_b):
    """None if a (angles/positions) and b (rates/velocities) are finite and within their limits, else why not."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    if (-lim_a <= a0 <= lim_a and -lim_a <= a1 <= lim_a and -lim_a <= a2 <= lim_a
            and -lim_b <= b0 <= lim_b and -lim_b <= b1 <= lim_b and -lim_b <= b2 <= lim_b):
        return None                  # every sample of a flight (NaN and inf fail these comparisons)
    if not all(math.isfinite(v) for v in a + b):
        return f"{name} not finite"
    if max(abs(v) for v in a) > lim_a or max(abs(v) for v in b) > lim_b:
        return f"{name} out of range"
    return None


def _bad_attitude(m):
    return _bad_sample("ATTITUDE", (m.roll, m.pitch, m.yaw), (m.rollspeed, m.pitchspeed, m.yawspeed),
                       MAX_ABS_ANGLE_RAD, MAX_ABS_RATE_RAD_S)


def _bad_position(m):
    return _bad_sample("LOCAL_POSITION_NED", (m.x, m.y, m.z), (m.vx, m.vy, m.vz), MAX_ABS_POS_M, MAX_ABS_VEL_M_S)
