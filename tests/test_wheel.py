"""The wheel built from this repo ships quadlink/ and sim_vehicle/ only (with their TOML data files): no test
tools (testkit/, tests/, bench/). And the installed code does not assume a checkout: unpacked outside the
repo, the demo starts sim-vehicle (quadlink.cli.procs) and flies."""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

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
    assert required == {"pymavlink", "numpy", "matplotlib"}, required      # the test tools are extras only


def test_demo_runs_from_the_unpacked_wheel_outside_the_checkout(wheel, tmp_path):
    """Unpacked = what pip installs into site-packages. The children (sim-vehicle) must import the wheel's code,
    not the repo's, and the run must not depend on the working directory being the checkout."""
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(site), "PYTHONNOUSERSITE": "1"}
    probe = subprocess.run([PYTHON, "-c", "import quadlink, sim_vehicle; print(quadlink.__file__); "
                            "print(sim_vehicle.__file__); print(quadlink.__version__)"],
                           cwd=work, env=env, capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0, probe.stderr
    q, s, version = probe.stdout.split()
    assert q.startswith(str(site)) and s.startswith(str(site)), probe.stdout
    assert version[0].isdigit() and version != "0+unknown"
    child = subprocess.run([PYTHON, "-c", "import subprocess, sys; from quadlink.cli import procs; "
                            "p = procs.start([sys.executable, '-c', 'import os, sim_vehicle; print(os.getcwd()); "
                            "print(sim_vehicle.__file__)'], stdout=subprocess.PIPE); print(p.communicate()[0].decode())"],
                           cwd=work, env=env, capture_output=True, text=True, timeout=60)
    cwd, child_pkg = child.stdout.split()
    assert Path(cwd) == work and child_pkg.startswith(str(site)), child.stdout + child.stderr   # not the checkout
    r = subprocess.run([PYTHON, "-m", "quadlink", "demo", "--out", "demo", "--quiet"], cwd=work, env=env,
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "Table I three ways" in r.stdout
    log = (work / "demo" / "sim_vehicle.log").read_text()
    assert "sim-vehicle:" in log and "Traceback" not in log
    assert not (REPO / "demo").exists()
