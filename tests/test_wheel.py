"""The wheel built from this repo ships quadlink/ and sim_vehicle/ only (with their TOML data files): no test
tools (testkit/, tests/, bench/). And the installed code does not assume a checkout: unpacked outside the
repo, the demo starts sim-vehicle (quadlink.cli.procs) and flies.

`quadlink demo` itself (Table I three ways, the report files) is checked on that same run: one demo flight
(~5.5 s of CPU) instead of a second, identical one from the checkout (the demo's code is the same; the
checkout's way of starting children, procs.child_env with the source tree on PYTHONPATH, is what every other
process test uses)."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from types import SimpleNamespace

import pytest

from conftest import PYTHON, REPO

pytestmark = [pytest.mark.process, pytest.mark.slow]

# what a copy of the source tree needs to build, without caches, venvs and run output
_IGNORE = shutil.ignore_patterns(".git", ".venv", "out", "build", "dist", "*.egg-info", "__pycache__",
                                 ".pytest_cache", ".ruff_cache", ".mypy_cache", "*.tlog")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """Build from a copy of the tree (setuptools writes build/ and *.egg-info next to the sources; parallel
    tests must not see that in the repo). No build isolation: the venv's setuptools, no download."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(REPO, src, ignore=_IGNORE)
    r = subprocess.run([PYTHON, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                        str(tmp / "dist"), str(src)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    (whl,) = (tmp / "dist").glob("quadlink-*.whl")
    return whl


def test_wheel_holds_the_two_packages_and_their_data_only(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/", 1)[0] for n in names}
    dist_info = {t for t in tops if t.endswith(".dist-info")}
    assert tops - dist_info == {"quadlink", "sim_vehicle"}, sorted(tops)
    for tool in ("testkit/", "tests/", "bench/", "conftest.py"):
        assert not any(n.startswith(tool) or f"/{tool}" in n for n in names), tool
    data = {n for n in names if n.endswith(".toml")}
    shipped_toml = {str(p.relative_to(REPO)) for d in ("airframes", "gains")
                    for p in (REPO / "quadlink" / d).glob("*.toml")}
    assert shipped_toml and shipped_toml <= data, shipped_toml - data
    assert "quadlink/cli/procs.py" in names and "sim_vehicle/__main__.py" in names
    (meta,) = [n for n in names if n.endswith(".dist-info/METADATA")]
    text = zipfile.ZipFile(wheel).read(meta).decode()
    assert "License: MIT" in text or "License-Expression: MIT" in text
    required = {line.split(":", 1)[1].strip().split(">")[0].split("=")[0].split(";")[0].strip().lower()
                for line in text.splitlines() if line.startswith("Requires-Dist:") and "extra ==" not in line}
    assert required == {"pymavlink", "fastcrc", "numpy", "matplotlib"}, required   # the test tools are extras only
    # and every third-party module the two packages import is declared: fastcrc (quadlink/link's CRC) came only
    # through pymavlink's own dependencies until 15 Dec 2026
    assert _third_party_imports() - OPTIONAL_IMPORTS == required, _third_party_imports()


# imported only by the optional parts, each declared in an extra of pyproject.toml (cluster, rotorpy)
OPTIONAL_IMPORTS = {"distributed", "rotorpy"}


def _third_party_imports() -> set:
    """Top-level modules imported anywhere in quadlink/ and sim_vehicle/ that are neither stdlib nor ours."""
    import ast
    import sys
    found = set()
    for pkg in ("quadlink", "sim_vehicle"):
        for path in (REPO / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found.update(a.name.split(".")[0] for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    found.add(node.module.split(".")[0])
    return found - set(sys.stdlib_module_names) - {"quadlink", "sim_vehicle"}


@pytest.fixture(scope="module")
def wheel_demo(wheel, tmp_path_factory) -> SimpleNamespace:
    """The wheel unpacked (= what pip installs into site-packages) outside the checkout, an import probe, a child
    started through quadlink.cli.procs, and `quadlink demo --out demo` run there with a minimal environment."""
    tmp = tmp_path_factory.mktemp("wheel_demo")
    site = tmp / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp / "elsewhere"
    work.mkdir()
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(site), "PYTHONNOUSERSITE": "1"}
    probe = subprocess.run([PYTHON, "-c", "import quadlink, sim_vehicle; print(quadlink.__file__); "
                            "print(sim_vehicle.__file__); print(quadlink.__version__)"],
                           cwd=work, env=env, capture_output=True, text=True, timeout=60)
    child = subprocess.run([PYTHON, "-c", "import subprocess, sys; from quadlink.cli import procs; "
                            "p = procs.start([sys.executable, '-c', 'import os, sim_vehicle; print(os.getcwd()); "
                            "print(sim_vehicle.__file__)'], stdout=subprocess.PIPE); print(p.communicate()[0].decode())"],
                           cwd=work, env=env, capture_output=True, text=True, timeout=60)
    demo = subprocess.run([PYTHON, "-m", "quadlink", "demo", "--out", "demo", "--quiet"], cwd=work, env=env,
                          capture_output=True, text=True, timeout=240)
    return SimpleNamespace(site=site, work=work, probe=probe, child=child, demo=demo, out=work / "demo")


def test_demo_runs_from_the_unpacked_wheel_outside_the_checkout(wheel_demo):
    """The children (sim-vehicle) must import the wheel's code, not the repo's, and the run must not depend on
    the working directory being the checkout."""
    site, work, probe, child, r = (wheel_demo.site, wheel_demo.work, wheel_demo.probe, wheel_demo.child,
                                   wheel_demo.demo)
    assert probe.returncode == 0, probe.stderr
    q, s, version = probe.stdout.split()
    assert q.startswith(str(site)) and s.startswith(str(site)), probe.stdout
    assert version[0].isdigit() and version != "0+unknown"
    cwd, child_pkg = child.stdout.split()
    assert Path(cwd) == work and child_pkg.startswith(str(site)), child.stdout + child.stderr   # not the checkout
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "Table I three ways" in r.stdout
    log = (work / "demo" / "sim_vehicle.log").read_text()
    assert "sim-vehicle:" in log and "Traceback" not in log
    assert not (REPO / "demo").exists()


def test_demo_prints_table_i_three_ways_and_writes_report(wheel_demo):
    """`quadlink demo`: starts the bundled vehicle itself (free loopback port, lockstep), flies the paper's step
    over real UDP, lands, prints Table I three ways and writes the report files (formerly tests/test_demo.py,
    which ran the same demo a second time from the checkout)."""
    p, out = wheel_demo.demo, wheel_demo.out
    assert p.returncode == 0, p.stdout + p.stderr
    text = p.stdout
    assert re.search(r"axis\s+\|\s+paper\s+simulate\s+flown", text), text
    for ax in "XYZ":
        row = next(line for line in text.splitlines() if line.startswith(ax + " "))
        assert row.count("|") == 3 and "-" not in row.split("|", 1)[1], row      # every cell has a number
    for name in ("metrics.json", "table1.txt", "table1.json", "internals.npz", "internals.csv", "flight.tlog",
                 "positions.png", "euler.png", "controls.png"):
        assert (out / name).stat().st_size > 0, name
    t = json.loads((out / "table1.json").read_text())
    assert set(t) == {"paper", "simulate", "flown"}
    assert t["paper"]["x"]["overshoot_pct"] == 15.2                           # the paper's Table I verbatim
    for ax in "xyz":                                                          # actuator output: same loop
        for key in ("rise_time_s", "settling_time_s"):
            a, b = t["simulate"][ax][key], t["flown"][ax][key]
            assert abs(a - b) <= 0.02 * a, (ax, key, a, b)
    m = json.loads((out / "metrics.json").read_text())
    assert m["lockstep"] is True and m["exit_code"] == 0
    assert all(abs(v - 10.0) <= 0.1 for v in m["final_offset"].values())
