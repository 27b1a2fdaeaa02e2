"""Telemetry log (.tlog) writer: the QGroundControl/MAVProxy format that pymavlink reads.

Each record is an 8-byte big-endian timestamp in microseconds followed by one raw MAVLink packet
(PYM `mavutil.mavlogfile`: `struct.unpack('>Q', ...)` then a packet). Both directions are logged.
The clock is pluggable: sim_vehicle passes its simulated clock so two lockstep runs give identical files.
"""
from __future__ import annotations

import struct
import time
from typing import Callable

_TS = struct.Struct(">Q")


def wall_clock_us() -> int:
    return int(time.time() * 1e6)


class TlogWriter:
    def __init__(self, path, clock_us: Callable[[], int] | None = None):
        self._f = open(path, "wb")
        self._clock = clock_us or wall_clock_us
        self._pack = _TS.pack
        self._write = self._f.write
        self.records = 0

    def write(self, packet) -> None:
        self._write(self._pack(max(0, int(self._clock())) & 0xFFFFFFFFFFFFFFFF))
        self._write(packet)
        self.records += 1

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()
