"""The unit/process guess of tests/conftest.py (pytest_collection_modifyitems): a test is `process` if its code -- the
test function or class, the fixtures it requests and, transitively, the module-level helpers they name (in the
test's module, in tests/conftest.py and tests/flyhelpers.py, and in the local modules it imports from tests/ and
testkit/) -- names anything in PROCESS_NAMES; else `unit`. A static walk over the sources with `ast`, cached; the
runtime guard in conftest.py catches what it misses."""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# Names whose use means a test talks over sockets or starts processes (the runtime guard below catches any miss).
PROCESS_NAMES = frozenset({
    "socket", "subprocess", "Popen", "proc", "start_process", "stop_process", "free_udp_port", "free_tcp_port",
    "MavConnection", "mavlink_connection", "Vehicle", "LocalCluster", "Client", "System", "procs",
    "DaskExecutor", "LocalExecutor", "ProcessPoolExecutor", "multiprocessing", "asyncio",
})
_HELPER_MODULES = ("conftest", "flyhelpers")     # tests/*.py helpers whose functions tests call by name
_KINDS = ("unit", "process")
_defs_cache: dict = {}


def _local_module(name: str) -> Path | None:
    """The file of a helper module that lives in this checkout outside the package: tests/X.py, testkit/X.py."""
    parts = name.split(".")
    for base in (REPO / "tests", REPO):
        f = base.joinpath(*parts).with_suffix(".py")
        if f.is_file() and (f.parent == REPO / "tests" or REPO / "testkit" in f.parents):
            return f
    return None


def _module_defs(path: Path) -> dict:
    """{top-level name: set of names referenced inside it} for one source file (methods fold into their class;
    module-level assignments count too). A name imported from a local helper module (tests/*.py, testkit/*)
    maps to what it refers to there, a whole imported helper module to all of its top-level names."""
    if path in _defs_cache:
        return _defs_cache[path]
    defs: dict = {}
    _defs_cache[path] = defs                  # (cycles: a module importing its importer)
    try:
        tree = ast.parse(path.read_text(), str(path))
    except (OSError, SyntaxError):
        return defs

    def refs_of(node) -> set:
        refs: set = set()
        for n in ast.walk(node):                   # one walk (three took ~1/3 of a worker's collection)
            if isinstance(n, ast.Name):
                refs.add(n.id)
            elif isinstance(n, ast.Attribute):
                refs.add(n.attr)
            elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                refs.update(a.arg for a in n.args.args + n.args.kwonlyargs)   # fixtures requested by parameter
            elif isinstance(n, (ast.ImportFrom, ast.Import)) and node is not tree:
                refs.update(local_import(n))     # an import inside a test: `from testkit import flightmatrix as fm`
        return refs

    def local_import(n) -> set:
        """An import inside a function of a local helper module (tests/*.py, testkit/*): its defs are merged into this
        module's (its own names first), so that `from testkit import flightmatrix as fm` in a test body and a call of
        fm.run_case reach run_case's names through the attribute; nothing else of the module is counted."""
        if isinstance(n, ast.ImportFrom):
            mods = [f"{n.module}.{a.name}" for a in n.names] + [n.module] if n.module and n.level == 0 else []
        else:
            mods = [a.name for a in n.names]
        for m in mods:
            sub = _local_module(m)
            if sub is not None and sub != path:
                defs.update({k: v for k, v in _module_defs(sub).items() if k not in defs})
        return set()

    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defs[node.name] = refs_of(node)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        defs.setdefault(n.id, set()).update(refs_of(node.value) if node.value else set())
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                sub = _local_module(f"{node.module}.{a.name}")
                if sub is not None:                                   # from testkit import flightmatrix as fm
                    defs.setdefault(a.asname or a.name, set()).update(_module_defs(sub).keys() | {"__module__"})
                    defs.update({k: v for k, v in _module_defs(sub).items() if k not in defs})
                    continue
                mod = _local_module(node.module)
                if mod is not None:                                   # from flyhelpers import Flight
                    other = _module_defs(mod)
                    defs.setdefault(a.asname or a.name, set()).update(other.get(a.name, set()))
                    defs.update({k: v for k, v in other.items() if k not in defs})
        elif isinstance(node, ast.Import):
            for a in node.names:
                mod = _local_module(a.name)
                if mod is not None:                                   # import testkit.fuzz as fz
                    other = _module_defs(mod)
                    defs.setdefault(a.asname or a.name.split(".")[0], set()).update(other.keys())
                    defs.update({k: v for k, v in other.items() if k not in defs})
    return defs


_uses_cache: dict = {}        # (module path, start names) -> bool
_merged_defs: dict = {}       # module path -> its defs with the helper modules' names


def _uses_processes(item) -> bool:
    """Whether the test's function (or class) or a fixture it requests reaches a PROCESS_NAMES name. Cached per
    module and start names: the parametrized cases of one test are walked once (every xdist worker collects
    all ~800 tests: this walk was ~0.5 s of each one's collection)."""
    path = Path(str(item.fspath))
    fn = getattr(item, "originalname", None) or item.name.split("[")[0]
    start = [item.cls.__name__] if getattr(item, "cls", None) is not None else [fn]
    start += [f for f in getattr(item, "fixturenames", ()) if f != "_unit_tests_stay_in_process"]
    key = (path, tuple(start))
    if key not in _uses_cache:
        _uses_cache[key] = _reaches_processes(path, start)
    return _uses_cache[key]


def _reaches_processes(path: Path, start: list) -> bool:
    defs = _merged_defs.get(path)
    if defs is None:
        defs = _merged_defs[path] = dict(_module_defs(path))
        for helper in _HELPER_MODULES:
            for k, v in _module_defs(REPO / "tests" / f"{helper}.py").items():
                defs.setdefault(k, v)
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
