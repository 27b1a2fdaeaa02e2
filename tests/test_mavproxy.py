"""MAVProxy (1.8.75) against `sim-vehicle --autopilot ardupilot` over real UDP: GUIDED, arm, takeoff to 5 m.

MAVProxy is driven through its interactive console on a pipe (its `--non-interactive` mode does not read
commands); an independent pymavlink observer link on the vehicle checks the result."""
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import PYTHON, free_udp_port

from quadlink.link import MavConnection

MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")


def _wait_output(path, text, timeout_s):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if text in path.read_text(errors="replace"):
            return
        time.sleep(0.2)
    raise AssertionError(f"MAVProxy never printed {text!r} within {timeout_s} s; output:\n"
                         + path.read_text(errors="replace")[-2000:])


def test_mavproxy_guided_arm_takeoff(proc, tmp_path):
    if not Path(MAVPROXY).exists():
        pytest.skip("mavproxy.py not installed (pip install mavproxy, in the [test] extra)")
    p_mp, p_obs = free_udp_port(), free_udp_port()
    obs = MavConnection(f"udpin:127.0.0.1:{p_obs}", 250, 1)
    out = tmp_path / "mavproxy.txt"
    try:
        proc([PYTHON, "-m", "sim_vehicle", "--autopilot", "ardupilot", "--quiet", "--speedup", "2",
              "--out", f"udpout:127.0.0.1:{p_mp}", "--out", f"udpout:127.0.0.1:{p_obs}"])
        with open(out, "w") as f:
            mp = proc([PYTHON, MAVPROXY, "--master", f"udpin:127.0.0.1:{p_mp}", "--state-basedir", str(tmp_path),
                       "--default-modules", "cmdlong,mode,arm,param,wp,rally,fence,misc"],
                      stdin=subprocess.PIPE, stdout=f, stderr=subprocess.STDOUT, cwd=str(tmp_path))

        def say(cmd):
            mp.stdin.write((cmd + "\n").encode())
            mp.stdin.flush()

        _wait_output(out, "online system 1", 60)
        _wait_output(out, "parameters", 60)           # MAVProxy's parameter download finished
        say("mode GUIDED")
        _wait_output(out, "DO_SET_MODE: ACCEPTED", 30)
        hb = obs.wait_message("HEARTBEAT", 10, lambda m: m.custom_mode == 4)
        assert hb is not None, "vehicle never reported GUIDED"
        say("arm throttle")
        _wait_output(out, "COMPONENT_ARM_DISARM: ACCEPTED", 30)
        say("takeoff 5")
        _wait_output(out, "NAV_TAKEOFF: ACCEPTED", 30)
        m = obs.wait_message("GLOBAL_POSITION_INT", 60, lambda m: m.relative_alt > 4800)
        assert m is not None, "no climb to 5 m"
        time.sleep(1.0)
        m = obs.wait_message("GLOBAL_POSITION_INT", 10)
        assert abs(m.relative_alt - 5000) < 200
        hb = obs.wait_message("HEARTBEAT", 10)
        assert hb.custom_mode == 4 and hb.base_mode & 128          # still GUIDED and armed
        assert mp.poll() is None
    finally:
        obs.close()
