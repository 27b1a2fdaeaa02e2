"""COMMAND_LONG client: send, wait for the COMMAND_ACK, retry with `confirmation` incremented.

Behaviour copied from MAVSDK's MavlinkCommandSender (reference §4.2 "COMMAND_LONG/INT"): 0.5 s timeout,
3 retries, `confirmation` + 1 on each retry; an ACK counts only if it is for our command and its target
fields are 0 or our own ids; IN_PROGRESS (5) restarts a longer timeout. Non-blocking: the flight loop keeps
streaming setpoints while a command is outstanding (PX4 leaves OFFBOARD if the stream pauses, and a lockstep
vehicle only advances when it gets setpoints), calling `service(now)` each iteration.
"""
from __future__ import annotations

from quadlink.link import mavlink

RESULT_NAMES = {e: v.name.replace("MAV_RESULT_", "") for e, v in mavlink.enums["MAV_RESULT"].items()}
CMD_NAMES = {e: v.name.replace("MAV_CMD_", "") for e, v in mavlink.enums["MAV_CMD"].items()}
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS


class Command:
    __slots__ = ("command", "params", "confirmation", "sent_at", "tries", "result", "result_param2",
                 "done", "timed_out", "deadline_s")

    def __init__(self, command, params):
        self.command, self.params = command, params
        self.confirmation = 0
        self.sent_at = 0.0
        self.tries = 0
        self.result = None
        self.result_param2 = 0
        self.done = False
        self.timed_out = False
        self.deadline_s = 0.0

    @property
    def accepted(self) -> bool:
        return self.done and self.result == ACCEPTED

    @property
    def name(self) -> str:
        return CMD_NAMES.get(self.command, str(self.command))

    def describe(self) -> str:
        if not self.done:
            return f"{self.name}: waiting for COMMAND_ACK"
        if self.timed_out:
            return f"{self.name}: no COMMAND_ACK after {self.tries} tries"
        extra = f" (result_param2={self.result_param2})" if self.result_param2 else ""
        return f"{self.name}: {RESULT_NAMES.get(self.result, self.result)}{extra}"


class CommandClient:
    def __init__(self, conn, target_system: int, target_component: int = 1, *,
                 timeout_s: float = 0.5, retries: int = 3, in_progress_timeout_s: float = 3.0):
        self.conn = conn
        self.target_system, self.target_component = target_system, target_component
        self.timeout_s, self.retries, self.in_progress_timeout_s = timeout_s, retries, in_progress_timeout_s
        self.pending: dict = {}          # command id -> Command (one outstanding per id, as MAVSDK)
        self.log: list = []              # finished commands, in order

    def send(self, command: int, *params: float, now: float) -> Command:
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        c = Command(command, p)
        old = self.pending.get(command)
        if old is not None:
            old.done, old.timed_out = True, True
        self.pending[command] = c
        self._transmit(c, now)
        return c

    def _transmit(self, c: Command, now: float) -> None:
        p = c.params
        self.conn.send(self.conn.mav.command_long_encode(self.target_system, self.target_component, c.command,
                                                         c.confirmation, *p))
        c.tries += 1
        c.sent_at = now
        c.deadline_s = now + self.timeout_s

    def handle(self, m, now: float) -> None:
        """Feed COMMAND_ACK messages (others are ignored)."""
        if m._header.msgId != mavlink.MAVLINK_MSG_ID_COMMAND_ACK:
            return
        h = m._header
        if h.srcSystem != self.target_system or h.srcComponent != self.target_component:
            return
        c = self.pending.get(m.command)
        if c is None:
            return
        ts, tc = getattr(m, "target_system", 0), getattr(m, "target_component", 0)
        if ts not in (0, self.conn.source_system) or tc not in (0, self.conn.source_component):
            return
        if m.result == IN_PROGRESS:
            c.deadline_s = now + self.in_progress_timeout_s
            return
        c.result, c.result_param2 = m.result, getattr(m, "result_param2", 0)
        c.done = True
        del self.pending[m.command]
        self.log.append(c)

    def settle(self, c: Command, result: int) -> None:
        """End an outstanding command with `result` (its effect was seen another way): no more retries."""
        if self.pending.get(c.command) is c:
            del self.pending[c.command]
        c.result, c.done = result, True
        self.log.append(c)

    def service(self, now: float) -> None:
        """Retry or give up on commands whose ACK is overdue."""
        for cmd, c in list(self.pending.items()):
            if now < c.deadline_s:
                continue
            if c.tries > self.retries:
                c.done, c.timed_out = True, True
                del self.pending[cmd]
                self.log.append(c)
                continue
            c.confirmation = min(c.confirmation + 1, 255)
            self._transmit(c, now)
