"""`quadlink demo`: starts the bundled vehicle itself (free loopback port, lockstep), flies the paper's step over
real UDP, lands, prints Table I three ways and writes the report files."""
from __future__ import annotations

import json
import re
import subprocess

from conftest import PYTHON, REPO


def test_demo_prints_table_i_three_ways_and_writes_report(tmp_path):
    out = tmp_path / "demo"
    p = subprocess.run([PYTHON, "-m", "quadlink", "demo", "--out", str(out), "--quiet"], cwd=REPO,
                       capture_output=True, text=True, timeout=180)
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
