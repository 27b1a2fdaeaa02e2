"""The rate-bounded UDP sender of testkit.fuzz: sends a Fuzzer's datagrams to one endpoint and counts what comes
back (valid replies by type, COMMAND_ACK results)."""
from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from quadlink.link import mavlink

if TYPE_CHECKING:
    from testkit.fuzz import Fuzzer

@dataclass
class SendReport:
    sent: int = 0
    send_errors: int = 0
    bytes: int = 0
    duration_s: float = 0.0
    by_kind: dict = field(default_factory=dict)
    by_expect: dict = field(default_factory=dict)
    replies: int = 0                       # valid MAVLink packets the target sent back to the fuzzer
    reply_types: dict = field(default_factory=dict)
    acks: dict = field(default_factory=dict)   # COMMAND_ACK result name -> count
    deadline_reached: bool = False         # stopped by stop_at_epoch_s before `count` was sent

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def send(dest, fuzzer: Fuzzer, count: int, rate_hz: float = 5000.0, stop: threading.Event | None = None,
         bind_host: str = "127.0.0.1", stop_at_epoch_s: float | None = None) -> SendReport:
    """Send `count` datagrams from `fuzzer` to dest=(host, port) at no more than rate_hz, reading (and
    counting) whatever the target sends back. Returns a SendReport. Stops early if `stop` is set or when the
    wall clock (time.time(), s since the epoch) reaches stop_at_epoch_s (report.deadline_reached)."""
    rep = SendReport()
    by_kind, by_expect, rtypes, acks = Counter(), Counter(), Counter(), Counter()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((bind_host, 0))
    s.setblocking(False)
    parser = mavlink.MAVLink(None, 255, 0)
    parser.robust_parsing = True
    t0 = time.perf_counter()
    # the deadline on perf_counter's scale (one conversion, here: the wall clock may be stepped meanwhile)
    end = math.inf if stop_at_epoch_s is None else t0 + (stop_at_epoch_s - time.time())
    period = 1.0 / rate_hz if rate_hz > 0 else 0.0
    try:
        for i, dg in enumerate(fuzzer.datagrams(count)):
            if stop is not None and stop.is_set():
                break
            due = t0 + i * period
            if due >= end or time.perf_counter() >= end:
                rep.deadline_reached = True
                break
            while True:
                now = time.perf_counter()
                if now >= due:
                    break
                # wait for the slot, reading replies meanwhile
                r, _, _ = select.select((s,), (), (), due - now)
                if r:
                    _read_replies(s, parser, rep, rtypes, acks)
            try:
                s.sendto(dg.data, dest)
                rep.sent += 1
                rep.bytes += len(dg.data)
                by_kind[dg.kind] += 1
                by_expect[dg.expect] += 1
            except OSError:
                rep.send_errors += 1
            if i % 64 == 0:
                _read_replies(s, parser, rep, rtypes, acks)
        time.sleep(0.05)
        _read_replies(s, parser, rep, rtypes, acks)
    finally:
        s.close()
    rep.duration_s = time.perf_counter() - t0
    rep.by_kind, rep.by_expect = dict(by_kind), dict(by_expect)
    rep.reply_types, rep.acks = dict(rtypes), dict(acks)
    return rep


def _read_replies(s, parser, rep, rtypes, acks) -> None:
    for _ in range(256):
        try:
            data = s.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            continue
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:        # noqa: BLE001 - replies are only counted
            msgs = []
        parser.buf = bytearray()
        parser.buf_index = 0
        for m in msgs:
            if m._header.msgId < 0:
                continue
            rep.replies += 1
            rtypes[m.get_type()] += 1
            if m.get_type() == "COMMAND_ACK":
                name = mavlink.enums["MAV_RESULT"].get(m.result)
                acks[name.name if name else str(m.result)] += 1
