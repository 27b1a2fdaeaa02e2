"""Import a script of bench/ (not a package) as a module, for the tests of its pure parts (its command line, its
closed-form helpers): `load_bench("matrix")` executes bench/matrix.py under the name bench_matrix."""
from __future__ import annotations

import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench"


def load_bench(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
