"""Process helpers for the fault, signing, filtering and security tests: sim_vehicle (VehicleProc) and
quadlink fly (FlyProc) as child processes, a ground station on a real UDP socket (Gcs), the `procs` fixture
that stops all of them, and start_pair (fly first, then the vehicle, plus a GCS listener).
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from conftest import PYTHON, free_udp_port, start_process, stop_process, wait_udp_bound
from quadlink.link import MavConnection, mavlink

PX4_OFFBOARD = 6 << 16
SUMMARY_RE = re.compile(r"rx (\d+) ok / (\d+) bad \(crc (\d+), signature (\d+)\), setpoints rejected (\d+), "
                        r"ignored (\d+), handler errors (\d+)")


# ---------------------------------------------------------------------- helpers
class VehicleProc:
    """sim_vehicle as a child process; stderr to a file; `summary()` parses its exit line."""

    def __init__(self, tmp: Path, *args, name="vehicle"):
        self.log_path = tmp / f"{name}.log"
        self._f = open(self.log_path, "wb")
        self.p = start_process([PYTHON, "-m", "sim_vehicle", *map(str, args)], stdout=self._f,
                               stderr=subprocess.STDOUT)
        self.local_ports = []

    def wait_started(self, timeout_s=20.0) -> "VehicleProc":
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            text = self.text()
            m = re.search(r"links: (.*?); (loopback only|NOT loopback)", text)
            if m:
                self.local_ports = [int(x) for x in re.findall(r"\(local [\d.]+:(\d+)\)", m.group(1))]
                return self
            if self.p.poll() is not None:
                raise AssertionError(f"sim_vehicle exited {self.p.returncode}: {text}")
            time.sleep(0.05)
        raise AssertionError(f"sim_vehicle did not start: {self.text()}")

    def text(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self) -> int | None:
        rc = stop_process(self.p)
        self._f.close()
        return rc

    def kill9(self) -> None:
        os.kill(self.p.pid, signal.SIGKILL)
        self.p.wait(5)

    def summary(self) -> dict:
        m = SUMMARY_RE.search(self.text())
        assert m, f"no summary line in the vehicle log:\n{self.text()[-2000:]}"
        keys = ("rx_ok", "rx_bad", "crc", "signature", "setpoints_rejected", "ignored", "handler_errors")
        return dict(zip(keys, map(int, m.groups())))


class FlyProc:
    """`quadlink fly` as a child process (stdout+stderr to a file, --out report dir)."""

    def __init__(self, tmp: Path, port: int, *args, name="fly", connect=None, report=True):
        self.out_dir = tmp / name
        self.log_path = tmp / f"{name}.log"
        self._f = open(self.log_path, "wb")
        argv = [PYTHON, "-m", "quadlink", "fly", "--connect", connect or f"udpin:127.0.0.1:{port}", "--frame", "paper",
                *(["--out", str(self.out_dir), "--no-plots"] if report else []), *map(str, args)]
        self.p = start_process(argv, stdout=self._f, stderr=subprocess.STDOUT)

    def text(self) -> str:
        return self.log_path.read_text(errors="replace")

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            m = re.search(pattern, self.text())
            if m:
                return m
            if self.p.poll() is not None:
                m = re.search(pattern, self.text())
                if m:
                    return m
                raise AssertionError(f"fly exited {self.p.returncode} before {pattern!r}:\n{self.text()[-3000:]}")
            time.sleep(0.02)
        raise AssertionError(f"no {pattern!r} within {timeout_s} s:\n{self.text()[-3000:]}")

    def wait(self, timeout_s: float) -> int:
        try:
            return self.p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"fly still running after {timeout_s} s:\n{self.text()[-3000:]}") from None

    def metrics(self) -> dict:
        return json.loads((self.out_dir / "metrics.json").read_text())

    def stop(self) -> int | None:
        rc = stop_process(self.p)
        self._f.close()
        return rc


class Gcs:
    """A ground-station-side listener (udpin) that tracks the autopilot's heartbeat and position."""

    def __init__(self, port: int | None = None, key: bytes | None = None):
        self.port = port or free_udp_port()
        self.conn = MavConnection(f"udpin:127.0.0.1:{self.port}", 255, 190)
        if key is not None:
            self.conn.setup_signing(key, link_id=7)
        self.heartbeats = []            # (wall, base_mode, custom_mode, system_status)
        self.pos = None                 # last LOCAL_POSITION_NED (x, y, z)
        self.n_pos = 0                  # LOCAL_POSITION_NED messages received (the GCS link streams it slowly)
        self.start = None               # first one
        self.msgs = []

    def pump(self, duration_s: float = 0.0, until=None) -> bool:
        t_end = time.monotonic() + duration_s
        while True:
            for m in self.conn.poll(0.02):
                if m.get_srcComponent() != 1:
                    continue
                t = m.get_type()
                if t == "HEARTBEAT":
                    self.heartbeats.append((time.monotonic(), m.base_mode, m.custom_mode, m.system_status))
                elif t == "LOCAL_POSITION_NED":
                    self.pos = (m.x, m.y, m.z)
                    self.n_pos += 1
                    if self.start is None:
                        self.start = self.pos
                self.msgs.append(m)
                if len(self.msgs) > 5000:
                    del self.msgs[:2500]
            if until is not None and until():
                return True
            if time.monotonic() >= t_end:
                return until is None

    @property
    def armed(self) -> bool:
        return bool(self.heartbeats) and bool(self.heartbeats[-1][1] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def custom_mode(self):
        return self.heartbeats[-1][2] if self.heartbeats else None

    def close(self):
        self.conn.close()


def ned_target(gcs: Gcs, paper_xyz) -> tuple:
    """The NED position of a paper-frame target relative to the start (x N, y W, z up)."""
    s = gcs.start
    return (s[0] + paper_xyz[0], s[1] - paper_xyz[1], s[2] - paper_xyz[2])


@pytest.fixture
def procs():
    """Collects VehicleProc/FlyProc/Gcs objects and stops/closes all of them at teardown."""
    items = []
    yield items
    for it in reversed(items):
        try:
            it.stop() if hasattr(it, "stop") else it.close()
        except Exception:       # noqa: BLE001 - teardown must reach every process
            pass


def start_pair(tmp, procs, *, veh_args=(), fly_args=(), gcs=True, via=None, report=True):
    """fly (udpin) first, then the vehicle sending to it (or to `via`, e.g. a relay), plus a GCS listener.
    report=False: no --out (the report's plots cost seconds of CPU after the flight)."""
    port = free_udp_port()
    g = None
    if gcs:
        g = Gcs()
        procs.append(g)
    fly = FlyProc(tmp, port, *fly_args, report=report)
    fly.port = port
    procs.append(fly)
    # fly binds its port before the vehicle starts sending (was a fixed 0.6 s sleep; the bind takes ~0.3 s at load 9)
    wait_udp_bound(port, alive=lambda: fly.p.poll() is None)
    outs = ["--out", f"udpout:127.0.0.1:{via(port) if via else port}"]
    if g is not None:
        outs += ["--out", f"udpout:127.0.0.1:{g.port}"]
    veh = VehicleProc(tmp, *outs, *veh_args)
    procs.append(veh)
    veh.wait_started()
    return fly, veh, g


def wait_text(proc, pattern, timeout_s):
    """Poll the process log every 5 ms; return the wall time the pattern first appeared."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if re.search(pattern, proc.text()):
            return time.monotonic()
        time.sleep(0.005)
    raise AssertionError(f"no {pattern!r} within {timeout_s} s:\n{proc.text()[-3000:]}")
