"""testkit.impair over real UDP sockets on 127.0.0.1: the statistics it produces are measured, not assumed."""
import json
import socket
import statistics
import struct
import subprocess
import time

import pytest

from conftest import PYTHON, REPO, free_udp_port, start_process, stop_process
from testkit.impair import Impairment, Relay

N = 1500


def udp(port=0):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    s.bind(("127.0.0.1", port))
    return s


def recv_all(sock, idle_s=0.3):
    """Every datagram until the socket has been quiet for idle_s."""
    out = []
    sock.settimeout(idle_s)
    while True:
        try:
            data, addr = sock.recvfrom(65536)
        except TimeoutError:
            return out
        out.append((time.monotonic(), data, addr))


def blast(sock, dest, n=N, gap_every=50, gap_s=0.002):
    """n numbered datagrams, paced so the kernel drops nothing (only the relay may lose packets)."""
    for i in range(n):
        sock.sendto(struct.pack("<I", i) + b"x" * 40, dest)
        if i % gap_every == gap_every - 1:
            time.sleep(gap_s)


def seqs(received):
    return [struct.unpack("<I", d[:4])[0] for _t, d, _a in received]


@pytest.fixture
def sink():
    s = udp()
    yield s
    s.close()


@pytest.fixture
def client():
    s = udp()
    yield s
    s.close()


def run_through(sink, client, n=N, **kw):
    relay = Relay(sink.getsockname(), **kw).start()
    try:
        blast(client, relay.listen_address, n)
        got = recv_all(sink)
    finally:
        stats = relay.stop()
    return got, stats


def test_clean_relay_is_lossless_and_ordered(sink, client):
    got, stats = run_through(sink, client)
    assert seqs(got) == list(range(N))
    assert stats["up"]["received"] == N and stats["up"]["sent"] == N and stats["up"]["dropped"] == 0


def test_loss_fraction_matches_setting_and_is_reproducible(sink, client):
    got, stats = run_through(sink, client, loss_pct=20.0, seed=7)
    delivered = seqs(got)
    frac = 1.0 - len(delivered) / N
    # 3 sigma of a binomial(1500, 0.2) fraction is 0.031
    assert abs(frac - 0.20) < 0.031, frac
    assert stats["up"]["dropped"] == N - len(delivered)          # no loss outside the relay
    assert delivered == sorted(delivered)                          # loss alone does not reorder
    got2, _ = run_through(sink, client, loss_pct=20.0, seed=7)
    assert seqs(got2) == delivered                                 # same seed, same packets lost
    got3, _ = run_through(sink, client, loss_pct=20.0, seed=8)
    assert seqs(got3) != delivered                                 # another seed, another pattern


def test_duplication_fraction(sink, client):
    got, stats = run_through(sink, client, dup_pct=10.0, seed=3)
    s = seqs(got)
    dups = len(s) - len(set(s))
    assert set(s) == set(range(N))
    assert dups == stats["up"]["duplicated"]
    assert abs(dups / N - 0.10) < 0.024, dups         # 3 sigma = 0.023


def test_reordering_swaps_neighbours(sink, client):
    got, stats = run_through(sink, client, reorder_pct=10.0, seed=5)
    s = seqs(got)
    assert sorted(s) == list(range(N))                # nothing lost or invented
    inversions = sum(1 for a, b in zip(s, s[1:]) if a > b)
    assert inversions == stats["up"]["reordered"]
    assert abs(inversions / N - 0.10) < 0.03, inversions
    # each inversion is a swap of neighbours: a held datagram leaves right after its successor
    for i, (a, b) in enumerate(zip(s, s[1:])):
        if a > b:
            assert a == b + 1, (i, a, b)


def echo_rtts(n, relay, client, period_s=0.01):
    rtts = []
    client.settimeout(1.0)
    for i in range(n):
        t0 = time.monotonic()
        client.sendto(struct.pack("<I", i), relay.listen_address)
        data, _ = client.recvfrom(64)
        assert struct.unpack("<I", data)[0] == i
        rtts.append(time.monotonic() - t0)
        time.sleep(period_s)
    return rtts


@pytest.fixture
def echo():
    import threading
    s = udp()
    stop = threading.Event()

    def run():
        s.settimeout(0.05)
        while not stop.is_set():
            try:
                d, a = s.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            s.sendto(d, a)
    t = threading.Thread(target=run, daemon=True)
    t.start()
    yield s
    stop.set()
    t.join(2)
    s.close()


@pytest.mark.realtime
def test_delay_is_added_each_way_and_jitter_spreads_it(echo, client):
    with Relay(echo.getsockname()) as r0:
        base = min(echo_rtts(40, r0, client))
    with Relay(echo.getsockname(), delay_ms=20.0) as r:
        rtts = echo_rtts(40, r, client)
    # 2 x 20 ms (once each way, not once or three times). Every round trip carries at least the delay (the relay
    # only adds): once each way is min >= 40 ms, once would be ~20 ms, three times >= 60 ms. The fastest of 40
    # round trips is judged, not the median: a loaded machine adds its scheduling delays to most of them (the
    # median read 48 ms at load 8, 57 ms at load 12, 73 ms at load 14), to the fastest one hardly at all.
    added = min(rtts) - base
    assert 0.038 <= added <= 0.055, (added, sorted(rtts)[:5])
    assert min(rtts) >= 0.040
    with Relay(echo.getsockname(), delay_ms=20.0, jitter_ms=10.0, seed=2) as rj:
        rtts_j = echo_rtts(80, rj, client)
    # The relay can only add delay, so lower bounds hold on any machine; what it adds is judged with order
    # statistics (a loaded machine adds scheduling outliers of tens of ms to a few round trips -- 81 ms was seen
    # with a second suite running -- which a max or a standard deviation would count as jitter).
    # Added delay = sum of two U(10, 30) ms (triangular on 20..60 ms): interquartile range
    # 2 * 20 * (1 - sqrt(1/2)) = 11.7 ms; 60 ms is its maximum.
    q1, _, q3 = statistics.quantiles(rtts_j, n=4)
    assert 0.008 < q3 - q1 < 0.016, (q1, q3)
    assert min(rtts_j) >= 0.019, min(rtts_j)
    within = sum(r <= 0.060 + base + 0.005 for r in rtts_j) / len(rtts_j)
    assert within >= 0.9, sorted(rtts_j)[-10:]


def test_per_direction_settings_and_client_address_remembered(echo):
    up = Impairment(delay_ms=30.0)
    down = Impairment()
    a, b = udp(), udp()
    try:
        with Relay(echo.getsockname(), up=up, down=down) as r:
            # only the up direction is delayed (both: >= 60 ms); the fastest of 10 round trips, as above (the
            # median read 40.3 ms at load 12)
            rtt = min(echo_rtts(10, r, a))
            assert 0.029 <= rtt <= 0.040, rtt
            # a second client gets its own upstream socket and only its own replies
            b.sendto(b"from-b", r.listen_address)
            b.settimeout(1.0)
            assert b.recvfrom(64)[0] == b"from-b"
            a.settimeout(0.2)
            with pytest.raises(socket.timeout):
                a.recvfrom(64)
            assert r.stats()["clients"] == 2
    finally:
        a.close()
        b.close()


def test_stop_frees_the_port_and_counts_discarded(sink, client):
    r = Relay(sink.getsockname(), delay_ms=500.0).start()
    port = r.listen_address[1]
    for i in range(10):
        client.sendto(b"q%d" % i, r.listen_address)
    time.sleep(0.1)
    stats = r.stop()
    assert not r._thread.is_alive()
    assert stats["up"]["discarded_at_stop"] == 10 and stats["up"]["sent"] == 0
    s = udp(port)                 # the port is free again
    s.close()


def test_bad_settings_refused():
    with pytest.raises(ValueError, match="loss_pct"):
        Impairment(loss_pct=150)
    with pytest.raises(ValueError, match="delay_ms"):
        Impairment(delay_ms=-1)


def test_cli_relays_and_reports_counters_on_sigterm(sink, client):
    port = free_udp_port()
    p = start_process([PYTHON, "-m", "testkit.impair", "--listen", f"127.0.0.1:{port}",
                       "--forward", f"127.0.0.1:{sink.getsockname()[1]}", "--loss", "50", "--seed", "1"],
                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert f"listening on 127.0.0.1:{port}" in line, line
        blast(client, ("127.0.0.1", port), 400)
        got = recv_all(sink)
        p.terminate()
        out, err = p.communicate(timeout=10)
    finally:
        stop_process(p)
    assert p.returncode == 0, err
    final = json.loads(out.split("impair: final ", 1)[1].splitlines()[0])
    assert final["up"]["received"] == 400
    assert final["up"]["sent"] == len(got) == 400 - final["up"]["dropped"]
    assert 0.4 < final["up"]["dropped"] / 400 < 0.6


def test_cli_bad_argument_is_one_line_error():
    r = subprocess.run([PYTHON, "-m", "testkit.impair", "--listen", "nope", "--forward", "127.0.0.1:1"],
                       capture_output=True, text=True, cwd=REPO, timeout=30)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "HOST:PORT" in r.stderr


@pytest.mark.unit
@pytest.mark.parametrize("extra, words", [
    (("--duration", "nan"), ("--duration", "nan")),        # ran forever: now >= nan is never true
    (("--duration", "-1"), ("--duration", "-1.0")),        # exited 0 at once
    (("--stats-every", "0"), ("--stats-every", "0.0")),
    (("--stats-every", "nan"), ("--stats-every", "nan")),
    (("--forward", "127.0.0.1:0"), ("--forward", "port 0")),
])
def test_bad_times_and_a_port_0_destination_are_refused_before_any_socket(extra, words, capsys):
    from testkit.impair import main
    argv = ["--listen", "127.0.0.1:0", "--forward", "127.0.0.1:47202"]
    if extra[0] == "--forward":
        argv = argv[:2]
    assert main(argv + list(extra)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words), err
