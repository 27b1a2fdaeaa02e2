"""testkit.fuzz: the generator makes what it says (checked by decoding with the link layer over real UDP),
is reproducible, and the sender keeps its rate bound."""
import json
import math
import socket
import subprocess
import time

import pytest

from conftest import PYTHON, REPO
from testkit.fuzz import FRAMING, SAFE, Fuzzer, send
from quadlink.link import MavConnection, mavlink

TS, TC = 1, 1
CTRL = (255, 190)
KEY = bytes(range(1, 33))


def deliver(datagrams, conn):
    """Send each datagram over real UDP to conn; return [(datagram, [decoded msgs])] in order."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    out = []
    try:
        for dg in datagrams:
            s.sendto(dg.data, conn.local_address)
            deadline = time.monotonic() + 1.0
            before = conn.stats.rx_datagrams
            msgs = []
            while conn.stats.rx_datagrams == before and time.monotonic() < deadline:
                msgs += conn.poll(0.05)
            assert conn.stats.rx_datagrams == before + 1, "datagram lost on loopback"
            out.append((dg, msgs))
    finally:
        s.close()
    return out


@pytest.fixture
def rx():
    c = MavConnection("udpin:127.0.0.1:0", 1, 1)
    yield c
    c.close()


def test_same_seed_same_bytes_other_seed_other_bytes():
    a = [d.data for d in Fuzzer(42, takeover=True).datagrams(500)]
    b = [d.data for d in Fuzzer(42, takeover=True).datagrams(500)]
    c = [d.data for d in Fuzzer(43, takeover=True).datagrams(500)]
    assert a == b
    assert a != c


def test_every_category_is_produced():
    fz = Fuzzer(1, takeover=True, signed_target=True, signing_key=KEY)
    kinds = {d.kind for d in fz.datagrams(3000)}
    assert kinds == set(FRAMING) | set(SAFE) | {"takeover", "unsigned_valid", "wrong_key", "stale_signed"}


def test_framing_damage_never_yields_a_valid_message(rx):
    fz = Fuzzer(3, kinds=["random_bytes", "random_magic", "truncated", "bitflip", "bad_crc"])
    res = deliver(list(fz.datagrams(1500)), rx)
    valid = [(dg.kind, [m.get_type() for m in msgs]) for dg, msgs in res if msgs]
    assert valid == []
    nonempty = sum(1 for dg, _ in res if dg.data)
    assert rx.stats.rx_bad >= nonempty - 5       # every damaged datagram is counted (empty ones aside)


def _finite(*xs):
    return all(math.isfinite(x) for x in xs)


def hostile_setpoint(m) -> bool:
    t = m.get_type()
    if t == "SET_ATTITUDE_TARGET":
        qn = math.sqrt(sum(x * x for x in m.q)) if _finite(*m.q) else float("nan")
        att_used = not (m.type_mask & 128)
        rates_used = (m.type_mask & 7) != 7
        return (not _finite(m.thrust) or not 0.0 <= m.thrust <= 1.0 or (att_used and not abs(qn - 1) < 1e-3)
                or (rates_used and not _finite(m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate))
                or (not att_used and (m.type_mask & 7) != 0) or bool(m.type_mask & 64))
    if t == "SET_POSITION_TARGET_LOCAL_NED":
        vals = (m.x, m.y, m.z, m.vx, m.vy, m.vz, m.afx, m.afy, m.afz, m.yaw)
        return (not _finite(*vals) or max(abs(v) for v in vals) > 1e6 or m.coordinate_frame not in (1, 7, 8, 9)
                or m.type_mask in (0, 0xFFFF, 0xF000) or bool(m.type_mask & 0x200))
    raise AssertionError(t)


def hostile_command(m) -> bool:
    t = m.get_type()
    if t == "SET_MODE":
        return not m.base_mode & 1
    p = [m.param1, m.param2, m.param3, m.param4]
    if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        return not (_finite(m.param1) and m.param1 in (0.0, 1.0))
    if m.command == mavlink.MAV_CMD_DO_SET_MODE:
        return not _finite(m.param1, m.param2) or m.param2 < 0 or m.param2 > 20
    if m.command in (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE):
        return not _finite(m.param1) or not 0 <= m.param1 < 65536 or not _finite(m.param2)
    return m.command not in mavlink.enums["MAV_CMD"] and not any(_finite(x) for x in p)


def test_invalid_content_is_well_formed_addressed_to_the_target_and_invalid(rx):
    fz = Fuzzer(4, kinds=["bad_setpoint", "bad_command", "bad_param", "bad_telemetry"])
    res = deliver(list(fz.datagrams(800)), rx)
    seen = set()
    for dg, msgs in res:
        assert len(msgs) == 1, (dg.kind, dg.data)
        m = msgs[0]
        t = m.get_type()
        seen.add(t)
        if dg.kind == "bad_setpoint":
            assert (m.target_system, m.target_component) == (TS, TC) and hostile_setpoint(m), m
        elif dg.kind == "bad_command":
            assert m.target_system == TS and hostile_command(m), m
        elif dg.kind == "bad_param":
            assert (m.target_system, m.target_component) == (TS, TC)
            if t == "PARAM_SET":
                assert (not _finite(m.param_value) or abs(m.param_value) >= 1e30 or m.param_type in (0, 11, 200, 255)
                        or m.param_id.encode() not in (b"COM_OF_LOSS_T", b"MPC_THR_HOVER")), m
        else:
            assert (m.get_srcSystem(), m.get_srcComponent()) == (TS, TC)
    assert {"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG", "COMMAND_INT", "PARAM_SET",
            "LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION"} <= seen


def test_foreign_content_is_for_or_from_someone_else(rx):
    fz = Fuzzer(5, kinds=["other_target", "other_source", "takeover"], controller=CTRL)
    res = deliver(list(fz.datagrams(600)), rx)
    for dg, msgs in res:
        (m,) = msgs
        src = (m.get_srcSystem(), m.get_srcComponent())
        if dg.kind == "other_target":
            tsys, tcomp = m.target_system, getattr(m, "target_component", 0)
            assert tsys != TS or tcomp not in (0, TC), m
        elif dg.kind == "other_source":
            assert src[0] != TS or src[1] != TC, m
        else:
            assert src != CTRL and src != (TS, TC) and m.target_system == TS, m


def test_signing_kinds_are_refused_by_a_signing_receiver_and_accepted_without_signing(rx):
    fz = Fuzzer(6, kinds=["unsigned_valid", "wrong_key", "stale_signed"], signing_key=KEY)
    dgs = list(fz.datagrams(300))
    plain = deliver(dgs, rx)
    assert all(len(msgs) == 1 for _, msgs in plain)          # well-formed: an unsigned receiver takes them all
    signed = MavConnection("udpin:127.0.0.1:0", 1, 1)
    try:
        signed.setup_signing(KEY, link_id=0)
        res = deliver(dgs, signed)
        assert [dg.kind for dg, msgs in res if msgs] == []
        assert signed.stats.rx_sig_rejected == len(dgs)
    finally:
        signed.close()


def test_oversize_payload_is_crc_valid_and_decodes_to_safe_content(rx):
    fz = Fuzzer(7, kinds=["oversize_payload"], role="vehicle")
    res = deliver(list(fz.datagrams(200)), rx)
    for dg, msgs in res:
        assert dg.data[1] == 255 and len(dg.data) == 10 + 255 + 2
        (m,) = msgs       # pymavlink truncates the payload to the message; the content is from the safe pool
        if m.get_type() in ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED") and m.target_system == TS \
                and m.target_component in (0, TC):
            assert hostile_setpoint(m)


def test_sender_rate_bound_and_delivery():
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 23)
    sink.bind(("127.0.0.1", 0))
    try:
        fz = Fuzzer(8, kinds=["random_bytes", "bad_setpoint", "bitflip"])
        rep = send(sink.getsockname(), fz, 2000, rate_hz=4000)
        assert rep.sent == 2000 and rep.send_errors == 0
        # the rate is a bound: 2000 at <= 4000/s cannot take less than 0.5 s (no upper bound: a loaded machine may
        # send slower; the achieved rate is printed by bench/timings.py)
        assert rep.duration_s >= 0.45, rep.duration_s
        sink.settimeout(0.3)
        n = 0
        try:
            while True:
                sink.recvfrom(65536)
                n += 1
        except TimeoutError:
            pass
        assert n == 2000
        assert sum(rep.by_kind.values()) == 2000
    finally:
        sink.close()


def test_cli_reports_what_it_sent(rx):
    r = subprocess.run([PYTHON, "-m", "testkit.fuzz", "--target", "udp", f"127.0.0.1:{rx.local_address[1]}",
                        "--count", "300", "--seed", "9", "--rate", "3000", "--role", "vehicle"],
                       capture_output=True, text=True, cwd=REPO, timeout=60)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout.split("fuzz: report ", 1)[1])
    assert rep["sent"] == 300
    t0 = time.monotonic()
    while rx.stats.rx_datagrams < 300 and time.monotonic() - t0 < 3:
        rx.poll(0.05)
    assert rx.stats.rx_datagrams == 300 and rx.stats.rx_bad > 0


def test_deadline_stops_the_sender_and_says_so():
    """stop_at_epoch_s ends sending at that wall-clock time: 0.3 s at <= 1000/s sends at most ~300 (+1 slot) of
    100000 and reports deadline_reached; a deadline already past sends nothing; one not reached changes nothing."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    try:
        dest = sink.getsockname()
        rep = send(dest, Fuzzer(3, role="vehicle"), 100_000, 1000.0, stop_at_epoch_s=time.time() + 0.3)
        assert rep.deadline_reached and 0 < rep.sent <= 301 and rep.duration_s < 5.0, rep
        past = send(dest, Fuzzer(3, role="vehicle"), 100, 1000.0, stop_at_epoch_s=time.time() - 1.0)
        assert past.deadline_reached and past.sent == 0
        full = send(dest, Fuzzer(3, role="vehicle"), 50, 5000.0, stop_at_epoch_s=time.time() + 60.0)
        assert not full.deadline_reached and full.sent == 50
    finally:
        sink.close()


def test_cli_lowers_its_own_priority():
    """--nice N: the fuzzer runs N above its parent's nice (measured from inside the child via /proc)."""
    import os
    code = ("import os,testkit.fuzz as f; b=os.getpriority(os.PRIO_PROCESS,0); f.lower_priority(5); "
            "print(os.getpriority(os.PRIO_PROCESS,0)-b)")
    r = subprocess.run([PYTHON, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    base = os.getpriority(os.PRIO_PROCESS, 0)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout) == min(5, 19 - base)


@pytest.mark.parametrize("args, word", [(["--nice", "25"], "--nice"), (["--stop-at-epoch-s", "nan"], "--stop-at-epoch-s")])
def test_cli_bad_priority_or_deadline_is_one_line_error(args, word):
    r = subprocess.run([PYTHON, "-m", "testkit.fuzz", "--target", "udp", "127.0.0.1:9", *args],
                       capture_output=True, text=True, cwd=REPO, timeout=30)
    assert r.returncode == 2 and word in r.stderr and r.stderr.strip().count("\n") == 0, r.stderr


def test_cli_bad_target_is_one_line_error():
    r = subprocess.run([PYTHON, "-m", "testkit.fuzz", "--target", "tcp", "127.0.0.1:1"],
                       capture_output=True, text=True, cwd=REPO, timeout=30)
    assert r.returncode == 2 and "udp HOST:PORT" in r.stderr and r.stderr.strip().count("\n") == 0


def test_oversize_datagrams_are_dropped_unparsed_and_cheap(rx):
    """One 64 KiB datagram of junk used to cost ~10-25 ms of parsing; now it is dropped unparsed (rx_oversize)
    and only the heartbeat behind it comes out. What that costs is printed by bench/timings.py, not asserted."""
    from quadlink.link.connection import MAX_DATAGRAM_BYTES
    fz = Fuzzer(10, kinds=["oversize_datagram"], role="vehicle")
    dgs = [d for d in fz.datagrams(60) if len(d.data) > MAX_DATAGRAM_BYTES][:40]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for d in dgs:
            s.sendto(d.data, rx.local_address)
        hb = rx.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        s.sendto(hb.pack(rx.mav), rx.local_address)
        t0 = time.monotonic()
        got = []
        while rx.stats.rx_datagrams < len(dgs) + 1 and time.monotonic() - t0 < 20:
            got += rx.poll(0.05)
    finally:
        s.close()
    assert rx.stats.rx_oversize == len(dgs) >= 30
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
