"""quadlink.link over real UDP/TCP on 127.0.0.1 (ports chosen by the OS, so parallel runs don't collide)."""
import os
import socket
import time

import pytest

from quadlink.link import LinkError, MavConnection, mavlink, parse_endpoint, parse_signing_key
from quadlink.link.endpoint import Endpoint

KEY = bytes(range(32))


def hb(conn):
    return conn.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3)


def wait_for(conn, type_, timeout=3.0):
    m = conn.wait_message(type_, timeout)
    assert m is not None, f"no {type_} within {timeout} s; stats {conn.stats.as_dict()}"
    return m


@pytest.fixture
def pair():
    srv = MavConnection("udpin:127.0.0.1:0", 1, 1)
    port = srv.local_address[1]
    cli = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)
    yield srv, cli
    cli.close()
    srv.close()


# ---------------------------------------------------------------- URLs
@pytest.mark.parametrize("url,kind,host,port", [
    ("udpin:127.0.0.1:14540", "udpin", "127.0.0.1", 14540),
    ("udp:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
    ("udpout:127.0.0.1:14550", "udpout", "127.0.0.1", 14550),
    ("tcp:127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
    ("tcpin:127.0.0.1:5760", "tcpin", "127.0.0.1", 5760),
    ("udpin://0.0.0.0:14540", "udpin", "0.0.0.0", 14540),
    ("udpin://:14540", "udpin", "0.0.0.0", 14540),
    ("udpout://127.0.0.1:14540", "udpout", "127.0.0.1", 14540),
    ("tcpout://localhost:5760", "tcp", "localhost", 5760),
    ("tcpin://0.0.0.0:5760", "tcpin", "0.0.0.0", 5760),
])
def test_parse_endpoint_forms(url, kind, host, port):
    assert parse_endpoint(url) == Endpoint(kind, host, port)


@pytest.mark.parametrize("url,named", [
    ("udpin:127.0.0.1", "missing ':PORT'"), ("serial:/dev/ttyUSB0:57600", "'serial'"),
    ("udpout:127.0.0.1:99999", "'99999'"), ("udpin:127.0.0.1:abc", "'abc'"),
    ("udp://127.0.0.1:14540", "ambiguous"), ("tcp://127.0.0.1:1", "ambiguous"),
    ("udpout:0.0.0.0:14550", "0.0.0.0"), ("udpout::14550", "needs a host"), ("", "''"),
    ("udpin:bad host:1", "'bad host'"), ("udpout:127.0.0.1:0", "non-zero"),
])
def test_parse_endpoint_rejects_with_value_named(url, named):
    with pytest.raises(LinkError) as e:
        parse_endpoint(url)
    msg = str(e.value)
    assert "\n" not in msg and repr(url) in msg and named in msg
    assert isinstance(e.value, ValueError)


def test_port_in_use_is_one_line_link_error():
    a = MavConnection("udpin:127.0.0.1:0")
    try:
        port = a.local_address[1]
        with pytest.raises(LinkError, match=f"port {port} is already in use") as e:
            MavConnection(f"udpin:127.0.0.1:{port}")
        assert "\n" not in str(e.value)
    finally:
        a.close()


# ---------------------------------------------------------------- traffic
def test_round_trip_udp(pair):
    srv, cli = pair
    cli.send(hb(cli))
    m = wait_for(srv, "HEARTBEAT")
    assert m.get_srcSystem() == 255 and m.get_srcComponent() == 190 and m.autopilot == 12
    assert m._header.incompat_flags == 0 and m.get_msgbuf()[0] == 0xFD      # MAVLink 2 on the wire
    srv.send(srv.mav.attitude_encode(1234, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0))
    a = wait_for(cli, "ATTITUDE")
    assert a.time_boot_ms == 1234 and a.get_srcSystem() == 1 and a.pitch == pytest.approx(-0.2)
    srv.source_system = 7
    srv.send(hb(srv))
    assert wait_for(cli, "HEARTBEAT").get_srcSystem() == 7
    assert srv.stats.rx_bad == 0 and cli.stats.rx_bad == 0


def test_udpin_replies_to_every_peer_heard():
    srv = MavConnection("udpin:127.0.0.1:0")
    port = srv.local_address[1]
    clients = [MavConnection(f"udpout:127.0.0.1:{port}", 200 + i, 1) for i in range(3)]
    silent = MavConnection(f"udpout:127.0.0.1:{port}", 250, 1)
    try:
        for c in clients:
            c.send(hb(c))
        deadline = time.monotonic() + 3
        while len(srv.peers) < 3 and time.monotonic() < deadline:
            srv.poll(0.05)
        assert len(srv.peers) == 3
        srv.send(srv.mav.system_time_encode(1, 2))
        for c in clients:
            assert wait_for(c, "SYSTEM_TIME").time_boot_ms == 2
        assert silent.poll(0.3) == []         # never sent anything, so gets nothing
    finally:
        for c in clients + [silent]:
            c.close()
        srv.close()


def test_tcp_round_trip():
    srv = MavConnection("tcpin:127.0.0.1:0")
    port = srv.local_address[1]
    cli = MavConnection(f"tcp:127.0.0.1:{port}", 255, 190)
    try:
        deadline = time.monotonic() + 3
        while not srv.peers and time.monotonic() < deadline:
            srv.poll(0.05)
        for i in range(20):                   # several packets in one stream read
            cli.send(cli.mav.system_time_encode(i, i))
        got = []
        deadline = time.monotonic() + 3
        while len(got) < 20 and time.monotonic() < deadline:
            got += [m.time_boot_ms for m in srv.poll(0.05) if m.get_type() == "SYSTEM_TIME"]
        assert got == list(range(20))
        srv.send(hb(srv))
        wait_for(cli, "HEARTBEAT")
    finally:
        cli.close()
        srv.close()


def _closed_tcp_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                  # nothing listens there now: a connect is refused (RST)
    return port


def _count_connects(monkeypatch) -> list:
    """Record every connect() of the link layer's TCP sockets (the attempts, not the time they take)."""
    calls: list = []
    real = socket.socket.connect

    class Counting(socket.socket):
        def connect(self, addr):
            calls.append(addr)
            return real(self, addr)

    import quadlink.link.connection as lc
    monkeypatch.setattr(lc.socket, "socket", Counting)
    return calls


def test_refused_tcp_connection_fails_at_the_first_attempt(monkeypatch):
    """ECONNREFUSED is the peer's answer "nothing listens here": one attempt, not retries until
    connect_timeout_s (which used to cost every refused `quadlink fly --connect tcp:...` 5 s)."""
    calls = _count_connects(monkeypatch)
    port = _closed_tcp_port()
    from quadlink.link.endpoint import LinkUnreachable
    with pytest.raises(LinkUnreachable, match=f"connection refused: nothing listens on 127.0.0.1:{port}"):
        MavConnection(f"tcp:127.0.0.1:{port}", 255, 190, connect_timeout_s=60)
    assert len(calls) == 1, calls


def test_wait_for_server_retries_a_refused_connection_until_it_listens(monkeypatch):
    """wait_for_server_s: a server that is still starting (refused at first) is connected once it listens."""
    calls = _count_connects(monkeypatch)
    port = _closed_tcp_port()
    srv = []
    import quadlink.link.connection as lc
    real_sleep = lc.time.sleep

    def sleep(s):                              # the server comes up after the link's second refused attempt
        if len(calls) == 2 and not srv:
            srv.append(MavConnection(f"tcpin:127.0.0.1:{port}"))
        real_sleep(s)
    monkeypatch.setattr(lc.time, "sleep", sleep)
    cli = MavConnection(f"tcp:127.0.0.1:{port}", 255, 190, wait_for_server_s=60)
    try:
        assert len(calls) == 3 and srv, calls
        cli.send(hb(cli))
        deadline = time.monotonic() + 3
        while not srv[0].peers and time.monotonic() < deadline:
            srv[0].poll(0.05)
        assert srv[0].peers
    finally:
        cli.close()
        for s in srv:
            s.close()


def test_malformed_datagrams_are_counted_not_raised(pair):
    srv, cli = pair
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = srv.local_address
    good = hb(cli).pack(cli.mav)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    flipped = bytearray(good)
    flipped[12] ^= 0x10
    junk = [b"", b"\x00" * 10, os.urandom(300), good[:7], good[:-3], bytes(bad_crc), bytes(flipped),
            b"\xfd\xff" + b"\x00" * 50, b"\xfe\x09\x00\x01\x01" + b"\x00" * 3]
    for j in junk:
        raw.sendto(j, dest)
    raw.sendto(good, dest)                     # a valid one after all that still parses
    raw.sendto(good + good[:5], dest)          # valid then truncated in the same datagram
    got = []
    deadline = time.monotonic() + 3
    while len(got) < 2 and time.monotonic() < deadline:
        got += srv.poll(0.05)
    raw.close()
    assert [m.get_type() for m in got] == ["HEARTBEAT", "HEARTBEAT"]
    st = srv.stats
    assert st.rx_crc_errors >= 2 and st.rx_truncated >= 3 and st.rx_bad >= 6
    assert st.rx_packets == 2


def test_random_bytes_flood_never_raises(pair):
    import random
    srv, cli = pair
    rng = random.Random(5)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    good = hb(cli).pack(cli.mav)
    for i in range(3000):
        if i % 3 == 0:
            d = bytearray(good)
            d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
            d = bytes(d)
        else:
            d = bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 280)))
            if i % 3 == 1:
                d = b"\xfd" + d
        raw.sendto(d, srv.local_address)
        if i % 200 == 0:
            srv.poll(0)
    raw.sendto(good, srv.local_address)
    deadline = time.monotonic() + 3
    seen = False
    while not seen and time.monotonic() < deadline:
        seen = any(m.get_type() == "HEARTBEAT" and m.get_msgbuf() == good for m in srv.poll(0.05))
    raw.close()
    assert seen and srv.stats.rx_bad > 1000


# ---------------------------------------------------------------- signing
def test_signing_accepts_signed_rejects_unsigned_and_wrong_key(pair):
    srv, cli = pair
    srv.setup_signing(KEY, link_id=1, sign_outgoing=True)
    cli.send(hb(cli))                          # unsigned
    assert srv.wait_message("HEARTBEAT", 0.5) is None
    assert srv.stats.rx_sig_rejected == 1
    cli.setup_signing(bytes(32), link_id=2)    # wrong key
    cli.send(hb(cli))
    assert srv.wait_message("HEARTBEAT", 0.5) is None
    assert srv.stats.rx_sig_rejected == 2
    cli.setup_signing(KEY, link_id=2)          # right key
    cli.send(hb(cli))
    m = wait_for(srv, "HEARTBEAT")
    assert m._signed and m._link_id == 2
    srv.send(srv.mav.system_time_encode(0, 9))  # srv signs; cli verifies
    r = wait_for(cli, "SYSTEM_TIME")
    buf = r.get_msgbuf()
    assert r._signed and buf[2] & 0x01 and len(buf) == 10 + buf[1] + 2 + 13   # header, payload, CRC, signature


def test_signing_allow_unsigned_callback_and_replay(pair):
    srv, cli = pair
    srv.setup_signing(KEY, link_id=1, allow_unsigned=lambda msg_id: msg_id == mavlink.MAVLINK_MSG_ID_RADIO_STATUS)
    cli.send(cli.mav.radio_status_encode(1, 2, 3, 4, 5, 6, 7))
    wait_for(srv, "RADIO_STATUS")
    cli.send(hb(cli))
    assert srv.wait_message("HEARTBEAT", 0.4) is None
    # replay of a correctly signed packet is rejected (timestamp not increasing)
    cli.setup_signing(KEY, link_id=3)
    pkt = hb(cli).pack(cli.mav)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.sendto(pkt, srv.local_address)
    wait_for(srv, "HEARTBEAT")
    raw.sendto(pkt, srv.local_address)
    assert srv.wait_message("HEARTBEAT", 0.4) is None
    # a forged signature block with a far-future timestamp must not lock the real sender out
    forged = bytearray(hb(cli).pack(cli.mav))
    forged[-12:-6] = b"\xff" * 6
    raw.sendto(bytes(forged), srv.local_address)
    cli.send(hb(cli))
    wait_for(srv, "HEARTBEAT")
    raw.close()
    assert srv.stats.rx_sig_rejected >= 3


def test_signing_key_parser_never_echoes_key(tmp_path):
    hexkey = KEY.hex()
    assert parse_signing_key(hexkey) == KEY
    assert parse_signing_key(hexkey.upper()) == KEY
    f = tmp_path / "k.txt"
    f.write_text(hexkey + "\n")
    assert parse_signing_key(f"@{f}") == KEY
    b = tmp_path / "k.bin"
    b.write_bytes(KEY)
    assert parse_signing_key(f"@{b}") == KEY
    secret = "zz" + hexkey[2:]
    for bad in (secret, hexkey[:-2], hexkey + "00", "@" + str(tmp_path / "missing")):
        with pytest.raises(LinkError) as e:
            parse_signing_key(bad)
        assert hexkey[4:20] not in str(e.value) and "\n" not in str(e.value)
    f.write_text(secret)
    with pytest.raises(LinkError) as e:
        parse_signing_key(f"@{f}")
    assert secret not in str(e.value)


# ---------------------------------------------------------------- tlog
def test_tlog_is_readable_by_pymavlink(tmp_path, pair):
    from pymavlink import mavutil
    srv, cli = pair
    path = tmp_path / "link.tlog"
    clock = iter(range(1_000_000, 10_000_000, 1000))
    logged = MavConnection(f"udpout:127.0.0.1:{srv.local_address[1]}", 42, 1, tlog=path,
                           tlog_clock_us=lambda: next(clock))
    try:
        for i in range(5):
            logged.send(logged.mav.system_time_encode(i, i))
        got = 0
        deadline = time.monotonic() + 3
        while got < 5 and time.monotonic() < deadline:
            got += sum(1 for m in srv.poll(0.05) if m.get_type() == "SYSTEM_TIME")
        srv.send(srv.mav.attitude_encode(77, 0, 0, 0, 0, 0, 0))
        wait_for(logged, "ATTITUDE")
    finally:
        logged.close()
    log = mavutil.mavlink_connection(str(path))
    msgs = []
    while True:
        m = log.recv_match()
        if m is None:
            break
        msgs.append(m)
    types = [m.get_type() for m in msgs]
    assert types == ["SYSTEM_TIME"] * 5 + ["ATTITUDE"], types
    assert [m.time_boot_ms for m in msgs[:5]] == list(range(5)) and msgs[5].time_boot_ms == 77
    assert msgs[0]._timestamp == pytest.approx(1.0) and msgs[5]._timestamp == pytest.approx(1.005)


def test_fast_datagram_framing_matches_pymavlink_robust_parser():
    """parse_datagram (bytes.find framing) must accept and count exactly what pymavlink's robust parser does."""
    import random
    from quadlink.link.parser import LinkStats, new_parser, parse_datagram, parse_into
    rng = random.Random(7)
    tx = new_parser(9, 1, None)
    good = [tx.heartbeat_encode(2, 12, 0, 0, 3).pack(tx), tx.attitude_encode(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(tx),
            tx.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(tx),
            tx.statustext_encode(6, b"hello", 0, 0).pack(tx)]
    v1 = b"\xfe\x09\x00\x01\x01\x00" + bytes(9) + b"\x00\x00"           # MAVLink 1 frame with a bad CRC
    dgs = []
    for i in range(3000):
        k = i % 7
        if k == 0:
            d = bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 400)))
        elif k == 1:
            d = bytearray(rng.choice(good))
            d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
        elif k == 2:
            g = rng.choice(good)
            d = g[:rng.randrange(1, len(g))]
        elif k == 3:
            d = b"".join(rng.choice(good) for _ in range(rng.randrange(1, 5)))
        elif k == 4:
            d = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 20))) + rng.choice(good) + v1
        elif k == 5:
            d = rng.choice(good) + bytes([0xFD, rng.randrange(256), rng.randrange(256)])
        else:
            d = b"\xfd" + bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 60)))
        dgs.append(bytes(d))
    sa, sb, oa, ob = LinkStats(), LinkStats(), [], []
    pa, pb = new_parser(1, 1, None), new_parser(1, 1, None)
    for d in dgs:
        parse_datagram(pa, memoryview(d), oa, sa, None, None)
        parse_into(pb, memoryview(d), ob, sb, None, None, True)
    assert [bytes(m.get_msgbuf()) for m in oa] == [bytes(m.get_msgbuf()) for m in ob] and len(oa) > 800
    assert sa.as_dict() == sb.as_dict()                                  # every counter, not only the total
    assert sa.rx_crc_errors > 300 and sa.rx_truncated > 300 and sa.rx_parse_errors > 300
