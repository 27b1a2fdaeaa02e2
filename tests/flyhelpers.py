"""Helpers for the `quadlink fly` / `quadlink demo` tests: a bundled vehicle and a controller as two real
processes talking MAVLink over loopback UDP on free ports. Every process is stopped by the `proc` fixture
(tests/conftest.py) or by the caller's finally.
"""
from __future__ import annotations

import csv
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

from conftest import PYTHON, free_udp_port, start_process, stop_process

FLY_TIMEOUT_S = 120.0


class LineReader:
    """Collects a pipe's lines in a thread, with the wall time each arrived."""

    def __init__(self, stream):
        self.lines: list = []
        self._cv = threading.Condition()
        self._t = threading.Thread(target=self._run, args=(stream,), daemon=True)
        self._t.start()

    def _run(self, stream):
        for raw in iter(stream.readline, b""):
            with self._cv:
                self.lines.append((time.monotonic(), raw.decode(errors="replace").rstrip("\n")))
                self._cv.notify_all()
        with self._cv:
            self._cv.notify_all()

    def wait_for(self, text: str, timeout_s: float):
        """Wall time of the first line containing text, or None after timeout_s."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while True:
                for t, line in self.lines:
                    if text in line:
                        return t
                left = deadline - time.monotonic()
                if left <= 0 or not self._t.is_alive():
                    return None
                self._cv.wait(min(left, 0.05))

    def text(self) -> str:
        self._t.join(5)
        return "\n".join(line for _, line in self.lines)


def vehicle_argv(autopilot: str, ports, *, lockstep=True, csv_log=None, extra=(), links=None):
    argv = [PYTHON, "-m", "sim_vehicle", "--autopilot", autopilot, "--quiet"]
    for url in links or [f"udpout:127.0.0.1:{p}" for p in ports]:
        argv += ["--out", url]
    if lockstep:
        argv.append("--lockstep")
    if csv_log:
        argv += ["--log", str(csv_log)]
    return argv + list(extra)


def fly_argv(port: int, output: str, out_dir=None, *extra, connect=None):
    argv = [PYTHON, "-m", "quadlink", "fly", "--connect", connect or f"udpin:127.0.0.1:{port}",
            "--frame", "paper", "--target", "10", "10", "10",
            "--output", output, "--hold", "2"]
    if out_dir:
        argv += ["--out", str(out_dir), "--no-plots"]     # figures cost ~1.3 s of CPU; test_wheel (the demo) checks them
    return argv + list(extra)


LOCKSTEP_STALE_S = "3"         # --stale-s of Flight's lockstep flights [s of wall time]


class Flight:
    """A vehicle + a `quadlink fly` process. Use as a context manager; both are stopped on exit."""

    # faster landing than the defaults (0.7 m/s, 2 s disarm delay) keeps the suite short; the landing logic
    # under test is the same
    FAST_LAND = {"px4": ("--param", "MPC_LAND_SPEED=3", "--param", "COM_DISARM_LAND=0.5"),
                 "ardupilot": ("--param", "LAND_SPEED=300")}

    def __init__(self, tmp: Path, autopilot: str, output: str, *, fly_extra=(), vehicle_extra=(), monitor=False,
                 lockstep=True, fast_land=True, link: str = "udp"):
        """link: udp (vehicle udpout -> our udpin, the PX4 SITL arrangement), udpout (vehicle listens, we send
        first) or tcp (vehicle tcpin server, we connect)."""
        if fast_land:
            vehicle_extra = tuple(vehicle_extra) + self.FAST_LAND[autopilot]
        if lockstep:
            # a lockstep vehicle's clock waits for us, so a slow frame on a loaded CI machine is no danger, but the
            # default 0.5 s wall-clock staleness limit aborted such flights (two suites side by side, load 13: one
            # frame took 0.55 s). The limit itself is tested where a test passes it (test_fly_faults, test_faults);
            # a test's own --stale-s comes later on the command line and wins
            fly_extra = ("--stale-s", LOCKSTEP_STALE_S) + tuple(fly_extra)
        # the vehicle's start-up on a loaded machine is no failure of the flight (a RotorPy vehicle imports SciPy first):
        # 60 s instead of fly's 15 s for its first HEARTBEAT; a test's own --heartbeat-timeout comes later and wins
        fly_extra = ("--heartbeat-timeout", "60") + tuple(fly_extra)
        self.tmp = Path(tmp)
        self.tmp.mkdir(parents=True, exist_ok=True)
        self.port = free_udp_port()
        self.monitor_port = free_udp_port() if monitor else None
        self.out_dir = self.tmp / f"fly_{autopilot}_{output}"
        self.vehicle_csv = self.tmp / f"vehicle_{autopilot}_{output}.csv"
        ports = [self.port] + ([self.monitor_port] if monitor else [])
        links = connect = None
        if link != "udp":
            vkind, ckind = {"udpout": ("udpin", "udpout"), "tcp": ("tcpin", "tcp")}[link]
            if link == "tcp":
                from conftest import free_tcp_port
                self.port = free_tcp_port()
            links = [f"{vkind}:127.0.0.1:{self.port}"] + [f"udpout:127.0.0.1:{p}" for p in ports[1:]]
            connect = f"{ckind}:127.0.0.1:{self.port}"
        self.link = link
        self.vargv = vehicle_argv(autopilot, ports, lockstep=lockstep, csv_log=self.vehicle_csv, extra=vehicle_extra,
                                  links=links)
        self.fargv = fly_argv(self.port, output, self.out_dir, *fly_extra, connect=connect)
        self.vehicle = self.fly = None
        self.monitor_conn = None

    def __enter__(self):
        if self.monitor_port:
            from quadlink.link import MavConnection
            self.monitor_conn = MavConnection(f"udpin:127.0.0.1:{self.monitor_port}", 250, 190)
        # udp: the controller binds its udpin port first, then the vehicle starts sending to it;
        # udpout/tcp: the vehicle listens first, then the controller connects / sends
        def start_fly():
            self.fly = start_process(self.fargv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            self.out = LineReader(self.fly.stdout)
            self.err = LineReader(self.fly.stderr)

        def start_vehicle():
            self.vehicle = start_process(self.vargv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            self.verr = LineReader(self.vehicle.stderr)

        first, second = (start_fly, start_vehicle) if self.link == "udp" else (start_vehicle, start_fly)
        first()
        from conftest import wait_tcp_listening, wait_udp_bound
        if self.link == "tcp":
            # a refused TCP connect fails at once (quadlink.link.connection): start quadlink once the vehicle's
            # tcpin server listens, however long its start takes on a loaded machine
            wait_tcp_listening(self.port, alive=lambda: self.vehicle.poll() is None)
        else:
            # udp: quadlink's udpin socket, udpout: the vehicle's, bound before the other side starts sending
            # (was a fixed 0.3 s / 1.0 s sleep)
            starter = self.fly if self.link == "udp" else self.vehicle
            wait_udp_bound(self.port, alive=lambda: starter.poll() is None)
        second()
        return self

    def wait(self, timeout_s: float = FLY_TIMEOUT_S) -> int:
        try:
            return self.fly.wait(timeout_s)
        except subprocess.TimeoutExpired:
            stop_process(self.fly)
            raise AssertionError(f"quadlink fly did not finish within {timeout_s} s:\n{self.err.text()}")

    def __exit__(self, *exc):
        for p in (self.fly, self.vehicle):
            if p is not None:
                stop_process(p)
        if self.monitor_conn is not None:
            self.monitor_conn.close()
        return False

    def metrics(self) -> dict:
        return json.loads((self.out_dir / "metrics.json").read_text())

    def vehicle_rows(self) -> list:
        """The vehicle's own CSV state log: (t_us, mode, armed, 12 states, 4 rotor speeds) per period."""
        with open(self.vehicle_csv) as f:
            return [r for r in csv.reader(f) if r and r[0].lstrip("-").isdigit()]


def offline_metrics(duration_s: float = 20.0) -> dict:
    from quadlink.analysis import metrics
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.sim.closedloop import simulate
    return metrics.sim_metrics(simulate(load_airframe(), load_gains(), (10.0, 10.0, 10.0), duration_s))


def python() -> str:
    return sys.executable
