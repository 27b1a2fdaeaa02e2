"""A signing timestamp file (--signing-timestamp-file, both programs) holding 2**48 or more: MAVLink 2's signature
timestamp has 48 bits. Before: accepted (15 digits were allowed), and every signed packet went out with the
truncated low 48 bits -- a timestamp its peers refuse as stale; the file then kept growing from there. Now one
line, exit 2, before any socket."""
from __future__ import annotations

import subprocess

import pytest

from conftest import PYTHON, free_udp_port

KEY = "ab" * 32


@pytest.mark.process
@pytest.mark.parametrize("program", [["-m", "sim_vehicle"], ["-m", "quadlink", "fly", "--target", "0", "0", "-1",
                                                             "--heartbeat-timeout", "0.2"]], ids=["sim-vehicle", "fly"])
@pytest.mark.parametrize("stored", [str(2 ** 48), "999999999999999"])
def test_timestamp_beyond_48_bits_is_one_line(tmp_path, program, stored):
    ts = tmp_path / "ts.txt"
    ts.write_text(stored + "\n")
    link = ["--out", f"udpout:127.0.0.1:{free_udp_port()}"] if program[1] == "sim_vehicle" else \
        ["--connect", f"udpin:127.0.0.1:{free_udp_port()}"]
    r = subprocess.run([PYTHON, *program, *link, "--signing-key", KEY, "--signing-timestamp-file", str(ts)],
                       capture_output=True, text=True, timeout=60)
    err = r.stderr.strip()
    assert r.returncode == 2 and "\n" not in err and "2**48" in err and stored[:10] in err, (r.returncode, err)
    assert ts.read_text().strip() == stored              # left as it was
