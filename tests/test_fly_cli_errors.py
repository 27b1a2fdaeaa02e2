"""`quadlink fly`'s first-use errors (issue 13 item 4): one line each, the documented exit code, and arguments
checked before anything is opened (`--target nan` never connects); the hint a PX4 user needs when no vehicle
answers, said once."""
from __future__ import annotations

import subprocess

import pytest

from conftest import PYTHON, free_udp_port
from quadlink.link.endpoint import LinkError, parse_endpoint


@pytest.mark.unit
@pytest.mark.parametrize("url, words", [
    ("udpin:14540", ("host is missing", "udpin:0.0.0.0:14540")),
    ("udpout:14550", ("host is missing", "udpout:127.0.0.1:14550")),
    ("/dev/ttyACM0", ("serial", "mavlink-router", "MAVProxy", "udpin:0.0.0.0:14540")),
    ("serial:/dev/ttyUSB0:57600", ("serial", "mavlink-router")),
])
def test_url_messages_say_what_to_write(url, words):
    with pytest.raises(LinkError) as ei:
        parse_endpoint(url)
    msg = str(ei.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def _fly(*args, timeout_s=60):
    return subprocess.run([PYTHON, "-m", "quadlink", "fly", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout_s)


@pytest.mark.process
@pytest.mark.parametrize("args, words", [
    ((), ("needs a target", "--target N E D", "--waypoints")),
    (("--target", "nan", "0", "-2"), ("--target must be three finite numbers", "nan")),
    (("--connect", "udpin:14540", "--target", 0, 0, -2), ("udpin:0.0.0.0:14540",)),
    (("--connect", "/dev/ttyACM0", "--target", 0, 0, -2), ("mavlink-router",)),
    (("--trajectory", "circle:radius=-1,period=8"), ("radius",)),
    (("--waypoints", "/nonexistent.csv"), ("cannot read",)),
    (("--target", 0, 0, -2, "--waypoints", "/x.csv"), ("exclude each other",)),
    (("--target", 0, 0, -2, "--fence-box", "nan"), ("--fence-box", "nan")),
    (("--target", 0, 0, -2, "--hover-throttle", "1.5"), ("--hover-throttle", "0.05..0.95", "1.5")),
])
def test_bad_arguments_are_refused_before_connecting(args, words):
    r = _fly(*args)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [x for x in (r.stdout + r.stderr).splitlines() if x.strip()]
    assert len(lines) == 1 and "connecting" not in lines[0], lines
    assert all(w in lines[0] for w in words), lines


@pytest.mark.process
def test_refused_tcp_connection_exits_1_no_vehicle():
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                    # nothing listens there now
    r = _fly("--connect", f"tcp:127.0.0.1:{port}", "--target", 0, 0, -2)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "cannot connect" in r.stderr and r.stderr.count("14540") >= 1


@pytest.mark.process
def test_no_vehicle_says_the_px4_hint_once():
    r = _fly("--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--target", 0, 0, -2, "--heartbeat-timeout", 0.5)
    assert r.returncode == 1, (r.stdout, r.stderr)
    text = r.stdout + r.stderr
    assert text.count("PX4 sends to udp 14540") == 1, text
    assert text.count("not done after") == 1, text


@pytest.mark.unit
@pytest.mark.parametrize("args, words", [
    # a NaN geofence compares False against every target: the fence would be off without a word
    (("--fence-box", "nan"), ("--fence-box", "nan")),
    (("--fence-box", "-1"), ("--fence-box", "> 0")),
    (("--ceiling", "nan"), ("--ceiling", "nan")),
    (("--ceiling", "-3"), ("--ceiling", ">= 0")),
    (("--hover-throttle", "nan"), ("--hover-throttle", "nan")),
    (("--hover-throttle", "0"), ("--hover-throttle", "0.05..0.95")),
    (("--hover-throttle", "2"), ("--hover-throttle", "2.0")),
    (("--source-system", "0"), ("--source-system", "1..255")),
    (("--source-system", "300"), ("--source-system", "300")),     # was: 'ubyte format requires ...' mid-flight
    (("--heartbeat-timeout", "nan"), ("--heartbeat-timeout", "nan")),
    (("--heartbeat-timeout", "0"), ("--heartbeat-timeout", "> 0")),
    (("--min-step-s", "inf"), ("--min-step-s", "inf")),
])
def test_every_number_is_checked_before_anything_opens(args, words):
    """config_from_args (what `quadlink fly` runs before opening a socket) names the bad value in one line."""
    import argparse

    from quadlink.cli.fly import add_arguments, config_from_args
    p = argparse.ArgumentParser()
    add_arguments(p)
    with pytest.raises(ValueError) as ei:
        config_from_args(p.parse_args(["--target", "0", "0", "-2", *args]))
    msg = str(ei.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


@pytest.mark.unit
def test_the_limits_themselves_are_accepted():
    import argparse

    from quadlink.cli.fly import add_arguments, config_from_args
    p = argparse.ArgumentParser()
    add_arguments(p)
    cfg = config_from_args(p.parse_args(["--target", "0", "0", "-2", "--ceiling", "0", "--hover-throttle", "0.05",
                                         "--source-system", "255", "--min-step-s", "0", "--hold", "0"]))
    assert cfg.fence.ceiling_m == 0.0 and cfg.hover_throttle == 0.05 and cfg.source_system == 255
