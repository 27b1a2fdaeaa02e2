"""Shared test fixtures: free ports and child processes that are always stopped; the unit/process markers.

    from conftest import free_udp_port, free_tcp_port, start_process, stop_process   # tests/ is on sys.path
    def test_x(proc):            # the `proc` fixture: proc(argv, **popen_kwargs) -> Popen, stopped at teardown
        p = proc([sys.executable, "-m", "sim_vehicle", "--out", f"udpout:127.0.0.1:{free_udp_port()}"])

Markers (registered in pyproject.toml, --strict-markers): every test is `unit` or `process`, and may also be
`slow`. A test marked by hand keeps its marker; otherwise `pytest_collection_modifyitems` below marks it
`process` if its code -- the test function, the fixtures it uses and, transitively, the module-level helpers
they call (here, in conftest.py and in flyhelpers.py) -- names anything in PROCESS_NAMES, else `unit`. That
guess is checked while the test runs: a `unit` test that creates a socket or starts a process fails at once
("... mark it process"), so `make check` (unit and not slow) can never silently start a flight.
"""
from __future__ import annotations

import ast
import multiprocessing.process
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


# ---------------------------------------------------------------------------------------------- markers
# Names whose use means a test talks over sockets or starts processes (the runtime guard below catches any miss).
PROCESS_NAMES = frozenset({
    "socket", "subprocess", "Popen", "proc", "start_process", "stop_process", "free_udp_port", "free_tcp_port",
    "MavConnection", "mavlink_connection", "Vehicle", "LocalCluster", "Client", "System", "procs",
    "DaskExecutor", "LocalExecutor", "ProcessPoolExecutor", "multiprocessing", "asyncio",
})
_HELPER_MODULES = ("conftest", "flyhelpers")     # tests/*.py helpers whose functions tests call by name
_KINDS = ("unit", "process")
_defs_cache: dict = {}


def _module_defs(path: Path) -> dict:
    """{top-level name: set of names referenced inside it} for one source file (methods fold into their class)."""
    if path not in _defs_cache:
        defs: dict = {}
        try:
            tree = ast.parse(path.read_text(), str(path))
        except (OSError, SyntaxError):
            tree = ast.Module(body=[], type_ignores=[])
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                refs = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
                refs |= {n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)}
                refs |= {a.arg for n in ast.walk(node) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
                         for a in n.args.args + n.args.kwonlyargs}          # fixtures requested by parameter
                defs[node.name] = refs
        _defs_cache[path] = defs
    return _defs_cache[path]


def _uses_processes(item) -> bool:
    defs: dict = {}
    for helper in _HELPER_MODULES:
        defs.update(_module_defs(REPO / "tests" / f"{helper}.py"))
    defs.update(_module_defs(Path(str(item.fspath))))
    fn = getattr(item, "originalname", None) or item.name.split("[")[0]
    start = [item.cls.__name__] if getattr(item, "cls", None) is not None else [fn]
    start += [f for f in getattr(item, "fixturenames", ()) if f != "_unit_tests_stay_in_process"]
    seen: set = set()
    todo = list(start)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        if name in PROCESS_NAMES:
            return True
        todo.extend(defs.get(name, ()))
    return False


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


class _NotInUnitTest(AssertionError):
    pass


@pytest.fixture(autouse=True)
def _unit_tests_stay_in_process(request, monkeypatch):
    """A `unit` test may not open a socket or start a process: the marker would send it to `make check`."""
    if request.node.get_closest_marker("process") or not request.node.get_closest_marker("unit"):
        yield
        return
    where = request.node.nodeid

    def refuse(what):
        def _refuse(*a, **kw):
            raise _NotInUnitTest(f"{where} is marked unit but {what}: mark it @pytest.mark.process "
                                 f"(or name what it uses in tests/conftest.py PROCESS_NAMES)")
        return _refuse

    monkeypatch.setattr(socket.socket, "__init__", refuse("opened a socket"))
    monkeypatch.setattr(subprocess.Popen, "__init__", refuse("started a process"))
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse("started a process"))
    yield
