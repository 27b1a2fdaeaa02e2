"""`make test`: the suite's two pytest runs, side by side (docs/testing.md, "The two parts side by side").

    realtime  the flights judged on real-time figures (marker `realtime`): one at a time, at a higher priority
              (nice -PRIORITY), output to out/realtime.log, printed when both parts have finished
    parallel  everything else on --workers pytest-xdist workers (--dist loadgroup), at the caller's priority

The flights a part starts inherit its priority (quadlink/cli/procs.py carries the nice into each child's
session), so the real-time flights get the CPU they ask for (~0.35 of a core on average) before anything else
on the machine, and the parallel part -- lockstep flights judged in vehicle time, unit tests, failsafe timeouts
with margins -- competes with the rest as before. Each part runs in a session of its own, so on Linux each is
its own autogroup (CONFIG_SCHED_AUTOGROUP schedules a session as one group): the real-time part's test
process does not share a group with the workers. Raising a priority needs CAP_SYS_NICE (root) or an
RLIMIT_NICE (`ulimit -e`); without it the two parts run one after the other (--fallback serial, the default),
or with --fallback lower side by side with the parallel part lowered (nice +PRIORITY) instead: the same on a
machine that runs only this suite, but on a machine busy with other work that starves the parallel part's
wall-clock tests (measured: six failsafe-timeout tests failed at load 11). A Ctrl-C (or SIGTERM) stops both
parts.

    python tests/run_suite.py [--workers N] [--priority N] [--serial] [-- PYTEST_ARGS...]

--serial runs the parallel part, then the real-time part, in the foreground, at the caller's priority (the
old `make test`). The exit code is the parallel part's if it failed, else the real-time part's; a part that
selected no test (PYTEST_ARGS naming a file without realtime tests) does not fail the run unless both did.
"""
from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

PYTEST = [sys.executable, "-m", "pytest", "-q"]


def _parts(workers: int, extra: list) -> tuple:
    parallel = PYTEST + ["-n", str(workers), "--dist", "loadgroup", "-m", "not realtime", *extra]
    realtime = PYTEST + ["-m", "realtime", *extra]
    return parallel, realtime


def _session(nice: int):
    """preexec_fn: die with this runner (SIGTERM), and run at `nice` (relative to the runner), the new session's
    autogroup included."""
    def pre():
        try:
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)       # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
        if nice:
            os.setpriority(os.PRIO_PROCESS, 0, os.getpriority(os.PRIO_PROCESS, 0) + nice)
            try:
                with open("/proc/self/autogroup", "w") as f:
                    f.write(str(os.getpriority(os.PRIO_PROCESS, 0)))
            except OSError:
                pass
    return pre


def can_raise_priority(by: int) -> bool:
    """Whether this process may lower its nice value by `by` (tried, then undone: raising it is always allowed)."""
    now = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, now - by)
    except PermissionError:
        return False
    os.setpriority(os.PRIO_PROCESS, 0, now)
    return True


def _stop(procs: list) -> None:
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + 15.0
    for p in procs:
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def _interrupt(*_):
    raise KeyboardInterrupt


NO_TESTS = 5          # pytest's exit code when nothing was collected / selected


def combined(par_rc: int, rt_rc: int) -> int:
    """One exit code for the two parts: a part that selected nothing (a -k or a file that has no realtime test)
    is fine if the other ran tests; both selecting nothing is still pytest's 5 (.ci/run: a suite that runs
    nothing is not a pass); otherwise the parallel part's failure first, then the realtime part's."""
    if par_rc in (0, NO_TESTS) and rt_rc in (0, NO_TESTS):
        return NO_TESTS if par_rc == rt_rc == NO_TESTS else 0
    return par_rc if par_rc not in (0, NO_TESTS) else rt_rc


def run_serial(workers: int, extra: list) -> int:
    parallel, realtime = _parts(workers, extra)
    rc = subprocess.call(parallel)
    rc2 = subprocess.call(realtime)
    return combined(rc, rc2)


def run_side_by_side(workers: int, priority: int, extra: list, log: Path, fallback: str = "serial") -> int:
    parallel, realtime = _parts(workers, extra)
    if can_raise_priority(priority):
        rt_nice, par_nice = -priority, 0
    elif fallback == "lower":
        rt_nice, par_nice = 0, priority
    else:
        print(f"cannot raise the realtime part's priority (nice -{priority}: needs CAP_SYS_NICE or RLIMIT_NICE): "
              "running the two parts one after the other", flush=True)
        return run_serial(workers, extra)
    log.parent.mkdir(parents=True, exist_ok=True)
    started: list = []
    old_term = signal.signal(signal.SIGTERM, _interrupt)
    try:
        with open(log, "wb") as f:
            rt = subprocess.Popen(realtime, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                  start_new_session=True, preexec_fn=_session(rt_nice))
        started.append(rt)
        print(f"realtime part (nice {rt_nice:+d}, beside the parallel part, output in {log}): "
              f"{shlex.join(realtime[1:])}", flush=True)
        print(f"parallel part (nice {par_nice:+d}): {shlex.join(parallel[1:])}", flush=True)
        par = subprocess.Popen(parallel, stdin=subprocess.DEVNULL, start_new_session=True,
                               preexec_fn=_session(par_nice))
        started.append(par)
        par_rc = par.wait()
        if rt.poll() is None:
            print("parallel part done; waiting for the realtime part", flush=True)
        rt_rc = rt.wait()
    except KeyboardInterrupt:
        print("\ninterrupted: stopping both parts", file=sys.stderr, flush=True)
        _stop(started)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old_term)
    print(f"== realtime part ({log}):", flush=True)
    sys.stdout.write(log.read_text(errors="replace"))
    sys.stdout.flush()
    return combined(par_rc, rt_rc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=6)
    ap.add_argument("--priority", type=int, default=10, metavar="N",
                    help="the realtime part runs at nice -N (or, without the privilege, the parallel part at +N)")
    ap.add_argument("--serial", action="store_true", help="the parallel part, then the realtime part")
    ap.add_argument("--fallback", choices=("serial", "lower"), default="serial",
                    help="without the privilege to raise a priority: run serially, or lower the parallel part")
    ap.add_argument("--log", type=Path, default=Path("out/realtime.log"))
    ap.add_argument("pytest_args", nargs="*", help="after --: passed to both pytest runs")
    a = ap.parse_args(argv)
    if a.workers < 1 or not 0 <= a.priority <= 19:
        ap.error(f"--workers must be >= 1 and --priority in 0..19, got {a.workers} and {a.priority}")
    if a.serial:
        return run_serial(a.workers, a.pytest_args)
    return run_side_by_side(a.workers, a.priority, a.pytest_args, a.log, a.fallback)


if __name__ == "__main__":
    sys.exit(main())
