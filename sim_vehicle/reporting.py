"""What the vehicle says, within budgets (a mixin of sim_vehicle.vehicle.Vehicle): log lines on stderr at most one a
second per key and LOG_LINES_PER_S in all, refusal STATUSTEXTs at most one a second per message and
REFUSAL_TEXTS_PER_S in all, ignored messages counted -- so hostile input cannot turn into a log or STATUSTEXT flood
on the other links (docs/sim_vehicle.md "Bad input")."""
from __future__ import annotations

import logging
import re
import time
from typing import Any

from quadlink.link import mavlink as ml

_log = logging.getLogger("sim_vehicle")
LOG_LINES_PER_S = 20          # stderr budget (hostile input must not turn into a log flood)
REFUSAL_TEXTS_PER_S = 5                 # refusal STATUSTEXTs per second, all kinds together
_DIGITS = re.compile(r"[-+]?[\d.]+(?:e[-+]?\d+)?")


class Reporting:
    """Vehicle's log / statustext / count_ignored; the attributes below are set in Vehicle.__init__."""

    cfg: Any
    t_us: int
    links: list
    ignored_messages: int
    _log_times: dict
    _log_window: list
    _st_times: dict
    _st_second: int
    _st_count: int

    def log(self, text: str, key: str | None = None) -> None:
        """A log line on stderr, at most one per second per key (so hostile input cannot flood it)."""
        if self.cfg.quiet:
            return
        k = key or _DIGITS.sub("#", text[:60])      # same message with other numbers: same key
        now = time.monotonic()
        if now - self._log_times.get(k, -10.0) < 1.0:
            return
        if now - self._log_window[0] >= 1.0:           # at most LOG_LINES_PER_S lines a second in all
            if self._log_window[2]:
                _log.warning("sim_vehicle: [%9.3f] (%d log lines suppressed)", self.t_us / 1e6, self._log_window[2])
            self._log_window = [now, 0, 0]
        if self._log_window[1] >= LOG_LINES_PER_S:
            self._log_window[2] += 1
            return
        self._log_window[1] += 1
        if len(self._log_times) > 4096:
            self._log_times.clear()
        self._log_times[k] = now
        _log.info("sim_vehicle: [%9.3f] %s", self.t_us / 1e6, text)

    def statustext(self, severity: int, text: str, refusal: bool = False) -> None:
        """STATUSTEXT on every link. refusal=True (answers to requests a peer can repeat at will): at most one a
        second per message and at most REFUSAL_TEXTS_PER_S of them in all, so hostile input (e.g. PARAM_SETs
        with ever-new names) cannot turn into a STATUSTEXT flood on the other links."""
        if refusal:
            k = "st:" + _DIGITS.sub("#", text)
            now = time.monotonic()
            if now - self._st_times.get(k, -10.0) < 1.0:
                return
            sec = int(now)
            if sec != self._st_second:
                self._st_second, self._st_count = sec, 0
            if self._st_count >= REFUSAL_TEXTS_PER_S:
                return
            self._st_count += 1
            if len(self._st_times) > 1024:
                self._st_times.clear()
            self._st_times[k] = now
        msg = ml.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0)
        for ln in self.links:
            ln.send(msg)
        self.log(text, key="st:" + text)

    def count_ignored(self, what: str) -> None:
        self.ignored_messages += 1
        self.log(f"ignored: {what} (total {self.ignored_messages})", key="ign:" + _DIGITS.sub("#", what[:40]))
