"""Shared test fixtures: free ports and child processes that are always stopped; the unit/process markers.

    from conftest import free_udp_port, free_tcp_port, start_process, stop_process   # tests/ is on sys.path
    def test_x(proc):            # the `proc` fixture: proc(argv, **popen_kwargs) -> Popen, stopped at teardown
        p = proc([sys.executable, "-m", "sim_vehicle", "--out", f"udpout:127.0.0.1:{free_udp_port()}"])

Markers (registered in pyproject.toml, --strict-markers): every test is `unit` or `process`, and may also be
`slow`. A test marked by hand keeps its marker; otherwise `pytest_collection_modifyitems` below marks it
`process` if its code -- the test function, the fixtures it uses and, transitively, the module-level helpers
they call (here, in conftest.py and in flyhelpers.py) -- names anything in PROCESS_NAMES (tests/markerwalk.py), else `unit`. That
guess is checked while the test runs: a `unit` test that creates a socket or starts a process fails at once
("... mark it process"), so `make check` (unit and not slow) can never silently start a flight.
"""
from __future__ import annotations

import json
import multiprocessing.process
import os
import resource
import socket
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import pytest

from rtlock import machine_lock
from markerwalk import _KINDS, PROCESS_NAMES, _uses_processes  # noqa: F401 (the unit/process guess)
from quadlink.cli import procs

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable

# The suite starts several hundred Python processes, each importing pymavlink's 2.4 MB generated dialect and our
# sources: without .pyc files that is ~0.55 s of compiling per start (0.85-0.95 s of CPU for a `quadlink fly`
# that exits at once, 0.30-0.35 s with them). pip installs with --no-compile, so the .pyc are written on first
# import -- unless PYTHONDONTWRITEBYTECODE is set, as it is in some shells: then they never are. The tests and
# their children write them (into .venv and the checkout's __pycache__/, both git-ignored). The Makefile
# unexports it for `make test` / `make check` too.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False
# numpy's OpenBLAS starts a thread per core at import and spins it up: 0.13 -> 0.085 s of CPU per `import numpy`
# with one thread (6 alternating starts each, load ~3), in each of the suite's several hundred processes (every
# quadlink and sim_vehicle start). Their arrays are a few to a few thousand floats: no BLAS call here gains from
# threads. Set before any test process or child imports numpy (xdist workers and flights inherit it).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

_lock = threading.Lock()
_handed_out: set = set()
# Test ports come from below the kernel's ephemeral range, so no socket that binds port 0 (every udpout link, every
# process of another suite) can take one between our check and the bind, and every suite on this machine shares one
# registry of ports handed out (a file per port, created with O_EXCL): a port is not handed out again, by any suite,
# for PORT_QUARANTINE_S, so a vehicle of a test that is still being stopped cannot send into a later test's
# controller. Two clean-clone suites side by side failed on both: 'port ... is already in use' (a port taken between
# check and bind) and 'system 1 component 1 is heard from two addresses' (another suite's vehicle on a reused port).
PORT_QUARANTINE_S = 900.0
_PORT_DIR = Path(os.environ.get("QUADLINK_TEST_PORT_DIR", f"/tmp/quadlink-test-ports-{os.getuid()}"))


def _port_range() -> tuple:
    """[lo, hi) below the ephemeral range (Linux: /proc/sys/net/ipv4/ip_local_port_range, default 32768-60999)."""
    try:
        lo_eph = int(open("/proc/sys/net/ipv4/ip_local_port_range").read().split()[0])
    except (OSError, ValueError, IndexError):
        lo_eph = 32768
    hi = min(lo_eph, 32768)
    return (max(hi - 12000, 10000), hi)


def _claim(port: int) -> bool:
    """Register `port` for this suite unless another one holds it (a registry file younger than the quarantine)."""
    path = _PORT_DIR / str(port)
    for _ in range(2):
        try:
            os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
            return True
        except FileExistsError:
            try:
                if time.time() - path.stat().st_mtime < PORT_QUARANTINE_S:
                    return False
                path.unlink()                         # an old claim: free again (retry the exclusive create once)
            except FileNotFoundError:
                pass
        except OSError:
            return True                               # no registry (read-only /tmp): the in-process set still holds
    return False


def _free_port(kind: int) -> int:
    """A port free right now on 127.0.0.1 (UDP and TCP), below the ephemeral range, not handed out before by this
    process nor by another suite on this machine within PORT_QUARANTINE_S."""
    import random
    lo, hi = _port_range()
    with _lock:
        try:
            _PORT_DIR.mkdir(mode=0o700, exist_ok=True)
        except OSError:
            pass
        rng = random.Random()
        for _ in range(2000):
            port = rng.randrange(lo, hi)
            if port in _handed_out or not _bind_free(port) or not _claim(port):
                continue
            _handed_out.add(port)
            return port
    raise RuntimeError(f"no free port found in {lo}..{hi - 1}")


def _bind_free(port: int) -> bool:
    for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
        s = socket.socket(socket.AF_INET, kind)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        finally:
            s.close()
    return True


def free_udp_port() -> int:
    return _free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    return _free_port(socket.SOCK_STREAM)


def wait_tcp_listening(port: int, timeout_s: float = 30.0, alive=None) -> bool:
    """True once a TCP socket listens on `port` (read from /proc/net/tcp, so no connection is made and the
    server sees no client), False after timeout_s or once alive() is false. A `tcp:` client is refused at once
    while nothing listens (quadlink.link.connection), so a test starts it only after the server it talks to has
    come up."""
    return _wait_socket(("/proc/net/tcp", "/proc/net/tcp6"), port, "0A", timeout_s, alive)      # 0A: LISTEN


def wait_udp_bound(port: int, timeout_s: float = 30.0, alive=None) -> bool:
    """True once a UDP socket is bound to `port` (/proc/net/udp: nothing is sent to it), False after timeout_s
    or once alive() is false (the process that should bind it has exited). A sender started before its peer's
    udpin socket exists loses its first datagrams (the vehicle's first HEARTBEAT: the controller then waits a
    second for the next); a fixed sleep before starting it (0.3 s per flight) is a guess either way: the bind took
    0.27-0.29 s after the start at load 9 (three `quadlink fly` starts), less on a quieter machine."""
    return _wait_socket(("/proc/net/udp", "/proc/net/udp6"), port, None, timeout_s, alive)


def _wait_socket(tables, port: int, state, timeout_s: float, alive) -> bool:
    want = f":{port:04X}"
    deadline = time.monotonic() + timeout_s
    while True:
        for table in tables:
            try:
                with open(table) as f:
                    for line in f.readlines()[1:]:
                        fields = line.split()
                        if fields[1].endswith(want) and (state is None or fields[3] == state):
                            return True
            except OSError:
                continue
        if time.monotonic() >= deadline or (alive is not None and not alive()):
            return False
        time.sleep(0.01)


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


# ---------------------------------------------------------------------------------------------- markers
def pytest_collection_modifyitems(config, items):
    both = []
    for item in items:
        kinds = {m.name for m in item.iter_markers() if m.name in _KINDS}
        if not kinds:
            item.add_marker(pytest.mark.process if _uses_processes(item) else pytest.mark.unit)
        elif len(kinds) > 1:
            both.append(item.nodeid)
    if both:          # `-m unit` would select them and the guard below would skip them: neither is true
        raise pytest.UsageError("marked both unit and process (a module-level pytestmark counts): "
                                + ", ".join(both))
    _schedule(items)


# Module-scoped fixtures that cost seconds (a wheel build, a 20 s simulate with figures, a batch run): the tests
# that share one go to one xdist worker (`--dist loadgroup`, as the Makefile runs), so it is built once, not once
# per worker that happens to get one of them (the wheel was built twice, at the very end of the run).
SHARED_FIXTURE_GROUPS = ("wheel", "paper_run", "fleet")


def _schedule(items) -> None:
    """xdist groups for the tests sharing an expensive module fixture, and the `slow` tests first: xdist hands
    tests out in this order, so the long ones start early instead of being the run's tail."""
    for item in items:
        for name in SHARED_FIXTURE_GROUPS:
            if name in getattr(item, "fixturenames", ()):
                item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}.{name}"))
    items.sort(key=lambda it: it.get_closest_marker("slow") is None)      # stable: the order within is kept


class _NotInUnitTest(AssertionError):
    pass


class UnitTestUsesProcesses(UserWarning):
    """Shown in pytest's warnings summary (also from xdist workers) for a misfiled `unit` test in a full run."""


@pytest.fixture(autouse=True)
def _unit_tests_stay_in_process(request, monkeypatch):
    """A `unit` test may not open a socket or start a process: the marker would send it to `make check`.
    When the run selects by marker (`-m unit...`, i.e. make check) such a test fails at once; in a full run
    (make test) it runs normally and is listed in the warnings summary: a misfiled new test is reported,
    not broken."""
    if request.node.get_closest_marker("process") or not request.node.get_closest_marker("unit"):
        yield
        return
    where = request.node.nodeid
    strict = "unit" in (request.config.getoption("markexpr", "") or "")
    warned: set = set()

    def refuse(what, original):
        def _refuse(*a, **kw):
            if strict:
                raise _NotInUnitTest(f"{where} is marked unit but {what}: mark it @pytest.mark.process "
                                     f"(or name what it uses in tests/markerwalk.py PROCESS_NAMES)")
            if what not in warned:
                warned.add(what)
                warnings.warn(UnitTestUsesProcesses(f"{where} is marked unit but {what}: mark it process"),
                              stacklevel=2)
            return original(*a, **kw)
        return _refuse

    monkeypatch.setattr(socket.socket, "__init__", refuse("opened a socket", socket.socket.__init__))
    monkeypatch.setattr(subprocess.Popen, "__init__", refuse("started a process", subprocess.Popen.__init__))
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start",
                        refuse("started a process", multiprocessing.process.BaseProcess.start))
    yield



# ---------------------------------------------------------------------------------------------- real-time flights
# The flights judged on real-time figures (marker `realtime`) run one at a time within a suite (tests/run_suite.py);
# this lock makes it one at a time on the machine, so that two suites side by side (two CI jobs on one runner, a
# developer's `make test` beside CI) do not fly them at the same moment: on 2 cores two fuzz flights together need
# more CPU than there is, at any priority (measured: quadlink at 4-117 of 250 ticks/s, its watchdog landing the
# vehicle; docs/testing.md "Background fuzzers"). A test waits for the lock at most REALTIME_LOCK_WAIT_S, then runs.
REALTIME_LOCK = Path(tempfile.gettempdir()) / f"quadlink-realtime-{os.getuid() if hasattr(os, 'getuid') else 0}.lock"
REALTIME_LOCK_WAIT_S = 900.0


@pytest.fixture(autouse=True)
def _one_realtime_flight_per_machine(request):
    if request.node.get_closest_marker("realtime") is None:
        yield
        return
    with machine_lock(REALTIME_LOCK, REALTIME_LOCK_WAIT_S):
        yield


# ---------------------------------------------------------------------------------------------- test costs
# `pytest --test-costs FILE` appends one JSON line per test: wall seconds (setup + call + teardown) and CPU
# seconds of the test process and of the children it reaped (every process the test started and stopped), so
# wait-dominated tests (wall >> CPU) and CPU-heavy ones can be told apart; the end of the run prints the sums
# and the 15 longest. docs/testing.md has the figures and the command.
def pytest_addoption(parser):
    parser.addoption("--test-costs", metavar="FILE", default=None,
                     help="append per-test wall / own CPU / children CPU seconds as JSON lines to FILE")


def _cpu_s() -> tuple:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    path = item.config.getoption("test_costs")
    if not path:
        yield
        return
    t0, (own0, kids0) = time.monotonic(), _cpu_s()
    yield
    t1, (own1, kids1) = time.monotonic(), _cpu_s()
    kind = next((m.name for m in item.iter_markers() if m.name in _KINDS), "?")
    row = {"test": item.nodeid, "kind": kind, "outcome": getattr(item, "_cost_outcome", "?"),
           "wall_s": round(t1 - t0, 3), "cpu_s": round(own1 - own0, 3),
           "children_cpu_s": round(kids1 - kids0, 3), "worker": os.environ.get("PYTEST_XDIST_WORKER", "-"),
           "load1": round(os.getloadavg()[0], 2)}
    with open(path, "a") as f:                  # one short write per line: workers append side by side
        f.write(json.dumps(row) + "\n")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    rep = (yield).get_result()
    if rep.when == "call" or not rep.passed:
        item._cost_outcome = rep.outcome if rep.when == "call" else f"{rep.outcome} in {rep.when}"


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    path = config.getoption("test_costs")
    if not path or os.environ.get("PYTEST_XDIST_WORKER") or not os.path.exists(path):
        return
    with open(path) as f:
        rows = [json.loads(line) for line in f if line.strip()]
    if not rows:
        return
    tr = terminalreporter
    tr.section(f"test costs ({path}: {len(rows)} tests)")
    for kind in _KINDS:
        rs = [r for r in rows if r["kind"] == kind]
        tr.write_line(f"{kind:8s} {len(rs):4d} tests: wall {sum(r['wall_s'] for r in rs):7.1f} s, CPU "
                      f"{sum(r['cpu_s'] for r in rs):6.1f} s own + {sum(r['children_cpu_s'] for r in rs):6.1f} s "
                      "children")
    for r in sorted(rows, key=lambda r: -r["wall_s"])[:15]:
        tr.write_line(f"{r['wall_s']:7.2f} s wall {r['cpu_s'] + r['children_cpu_s']:6.2f} s CPU  {r['test']}")
