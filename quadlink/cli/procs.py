"""Child processes for the demo, the benchmarks and the tests: one way to start and stop them.

A child runs in its own session (so a Ctrl-C in the terminal reaches only the parent, which then stops it
cleanly), imports the same quadlink/sim_vehicle as its parent, is unbuffered, and -- on Linux -- gets SIGTERM
from the kernel if its parent dies without stopping it (prctl PR_SET_PDEATHSIG), so a killed test run or demo
leaves no sim_vehicle behind. Nothing here assumes a checkout: from an installed wheel the children find the
packages where the parent did (site-packages), and they run in the caller's working directory.
"""
from __future__ import annotations

import ctypes
import os
import signal
import site
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]   # the directory holding quadlink/ (a source tree or site-packages)
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:      # runs in the child between fork and exec
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass                          # not Linux: the parent's finally/stop() is the only guard
    _keep_niceness()


def _keep_niceness() -> None:
    """The new session puts the child in a new autogroup (Linux with CONFIG_SCHED_AUTOGROUP), scheduled as one
    nice-0 group whatever the parent's nice: carry the nice over to it, so a run at another priority stays there
    (`make test` runs its real-time flights at a higher priority than the rest: tests/run_suite.py). Best effort:
    a negative nice needs the privilege the parent had, and the kernel limits unprivileged changes to ten a
    second."""
    try:
        nice = os.getpriority(os.PRIO_PROCESS, 0)
        if nice != 0:
            with open("/proc/self/autogroup", "w") as f:
                f.write(str(nice))
    except (OSError, AttributeError):
        pass


def _site_dirs() -> set:
    dirs = list(site.getsitepackages()) + [site.getusersitepackages()]
    return {Path(d).resolve() for d in dirs if d}


def child_env(extra: dict | None = None) -> dict:
    """The parent's environment, unbuffered; a source tree (not a site directory) goes first on PYTHONPATH so
    that `python -m sim_vehicle` (and, in a checkout, `-m testkit.fuzz`) import the parent's code."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if ROOT not in _site_dirs():          # site-packages before the standard library would shadow it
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
        return subprocess.Popen(argv, env=child_env(env), cwd=None if cwd is None else str(cwd),
                                start_new_session=True,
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
