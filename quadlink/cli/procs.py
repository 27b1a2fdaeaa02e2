"""Child processes for the demo, the benchmarks and the tests: one way to start and stop them.

A child runs in its own session (so a Ctrl-C in the terminal reaches only the parent, which then stops it
cleanly), finds this checkout first on PYTHONPATH, is unbuffered, and -- on Linux -- gets SIGTERM from the
kernel if its parent dies without stopping it (prctl PR_SET_PDEATHSIG), so a killed test run or demo leaves no
sim_vehicle behind.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]   # the directory holding quadlink/ (checkout or site-packages)
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:      # runs in the child between fork and exec
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass                          # not Linux: the parent's finally/stop() is the only guard


def child_env(extra: dict | None = None) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    if extra:
        env.update(extra)
    return env


def start(argv, log_path: str | Path | None = None, *, env: dict | None = None, cwd=None, **popen_kw) -> subprocess.Popen:
    """Start argv; stdout+stderr go to log_path (or DEVNULL, unless given in popen_kw)."""
    popen_kw.setdefault("stdin", subprocess.DEVNULL)
    f = open(log_path, "wb") if log_path else None
    if f is not None:
        popen_kw.setdefault("stdout", f)
        popen_kw.setdefault("stderr", subprocess.STDOUT)
    elif "stdout" not in popen_kw:
        popen_kw["stdout"] = subprocess.DEVNULL
    try:
        return subprocess.Popen(argv, env=child_env(env), cwd=str(cwd or ROOT), start_new_session=True,
                                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
                                **popen_kw)
    finally:
        if f is not None:
            f.close()


def stop(p: subprocess.Popen, sig=signal.SIGTERM, timeout_s: float = 10.0) -> int | None:
    """Send sig, wait, then SIGKILL the child's whole process group. Returns the exit code."""
    if p.poll() is None:
        try:
            p.send_signal(sig)
            p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            pass
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            p.kill()
        p.wait(timeout_s)
    return p.returncode


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago (for a child that must bind it itself; prefer port 0 otherwise)."""
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, 0))
        return s.getsockname()[1]
    finally:
        s.close()
