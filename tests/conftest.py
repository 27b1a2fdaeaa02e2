"""Shared test fixtures: free ports and child processes that are always stopped.

    from conftest import free_udp_port, free_tcp_port, start_process, stop_process   # tests/ is on sys.path
    def test_x(proc):            # the `proc` fixture: proc(argv, **popen_kwargs) -> Popen, stopped at teardown
        p = proc([sys.executable, "-m", "sim_vehicle", "--out", f"udpout:127.0.0.1:{free_udp_port()}"])
"""
from __future__ import annotations

import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from quadlink.cli import procs

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable

_lock = threading.Lock()
_handed_out: set = set()


def _free_port(kind: int) -> int:
    """A port that is free right now on 127.0.0.1 and not handed out before in this process."""
    with _lock:
        for _ in range(200):
            s = socket.socket(socket.AF_INET, kind)
            try:
                s.bind(("127.0.0.1", 0))
                port = s.getsockname()[1]
            finally:
                s.close()
            if port not in _handed_out:
                _handed_out.add(port)
                return port
    raise RuntimeError("no free port found")


def free_udp_port() -> int:
    return _free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    return _free_port(socket.SOCK_STREAM)


def start_process(argv, *, env=None, cwd=None, **kw) -> subprocess.Popen:
    """Start a child in its own process group (quadlink.cli.procs: dies with this test process if it is killed);
    stdin DEVNULL, output as given in kw (default DEVNULL)."""
    return procs.start(argv, env=env, cwd=cwd, **kw)


def stop_process(p: subprocess.Popen, timeout_s: float = 5.0) -> int | None:
    """SIGTERM, wait, then SIGKILL the process group. Returns the exit code."""
    return procs.stop(p, timeout_s=timeout_s)


@pytest.fixture
def proc():
    started: list = []

    def _start(argv, **kw):
        p = start_process(argv, **kw)
        started.append(p)
        return p

    try:
        yield _start
    finally:
        for p in started:
            stop_process(p)
