"""sim-vehicle as a real process: default stream rates on the wire in vehicle time (PX4 onboard + GCS links,
ArduPilot), the new options' one-line errors."""
import subprocess
import time

import pytest

from conftest import PYTHON, REPO, free_udp_port, start_process, stop_process

from quadlink.link import MavConnection

SIM = [PYTHON, "-m", "sim_vehicle"]


def _listen(conns, wall_s):
    """Collect ATTITUDE per connection for wall_s; rate in vehicle time from time_boot_ms."""
    stamps = [[] for _ in conns]
    # the window starts when the vehicle is up (a loaded machine can take seconds to start the process)
    for c in conns:
        assert c.wait_message("HEARTBEAT", 60.0) is not None, "no HEARTBEAT: the vehicle did not start"
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        for k, c in enumerate(conns):
            for m in c.poll(0.01):
                if m.get_type() == "ATTITUDE":
                    stamps[k].append(m.time_boot_ms)
    rates = []
    for ts in stamps:
        ts = sorted(set(ts))
        assert len(ts) > 3, "no ATTITUDE stream"
        rates.append((len(ts) - 1) / ((ts[-1] - ts[0]) / 1e3))
    return rates


@pytest.mark.parametrize("autopilot,expect", [("px4", (100.0, 15.0)), ("ardupilot", (1.0, 1.0))])
def test_default_attitude_rates_on_the_wire(autopilot, expect):
    ports = [free_udp_port(), free_udp_port()]
    conns = [MavConnection(f"udpin:127.0.0.1:{p}") for p in ports]
    p = start_process(SIM + ["--autopilot", autopilot, "--quiet", "--speedup", "2"]
                      + [a for port in ports for a in ("--out", f"udpout:127.0.0.1:{port}")])
    try:
        rates = _listen(conns, 4.0 if autopilot == "px4" else 5.0)
        assert rates[0] == pytest.approx(expect[0], rel=0.05) and rates[1] == pytest.approx(expect[1], rel=0.05)
    finally:
        stop_process(p)
        for c in conns:
            c.close()


@pytest.mark.parametrize("args,named", [(["--inner-loop", "betaflight"], "betaflight"),
                                        (["--latency-ms", "-5"], "-5"), (["--noise", "1", "2", "3", "4", "5"], "4"),
                                        (["--noise", "nan"], "nan")])
def test_bad_inner_options_one_line_exit_2(args, named):
    r = subprocess.run(SIM + args + ["--out", f"udpin:127.0.0.1:{free_udp_port()}"], capture_output=True,
                       text=True, timeout=60, cwd=str(REPO))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], r.stderr
