"""The telemetry's sample interval on a real link, measured so that the host's load does not move it
(offboard/compensate.sample_interval_s, probe_interval_s; the z slope bound it feeds: tests/test_z_switch_link.py).

The first version (a1501e3, reverted in a0f91b9) took the median interval between the samples the probe *saw*, one
per read: the newest of a read. On a loaded machine reads batch, so that median grew with the load and the z loop's
gain fell with it (a clean-clone CI at load 15 failed a 20 %-loss flight). Now the figure is the vehicle-time span
over the increase of tel.n_samples, which counts every sample of every read. Checked three ways: offline on
observation sequences batched every way; with real processes (a real-time bundled vehicle, `quadlink fly`, UDP)
through a relay that releases the vehicle's datagrams in bursts, so that every read batches by construction; and
beside a CPU hog on both cores against the same flight without it."""
from __future__ import annotations

import random
import re
import select
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

from conftest import PYTHON, start_process, stop_process
from flyhelpers import Flight
from quadlink.offboard import compensate

TS_S = 0.02                     # the bundled vehicle's stream at --telemetry-hz 50
SAID = re.compile(r"telemetry every ([0-9.]+) ms")


def _observed(stamps, batches):
    """(n_samples, t_s) as a probe sees them when the samples arrive in reads of the given sizes."""
    out, n = [], 0
    for k in batches:
        n += k
        if n > len(stamps):
            break
        out.append((n, stamps[n - 1]))
    return out


def test_every_batching_of_the_reads_gives_the_same_interval():
    stamps = [0.024] + [0.04 + i * TS_S for i in range(60)]     # the bundled vehicle's first stamp is off the grid
    one_by_one = compensate.sample_interval_s(_observed(stamps, [1] * 61))
    assert one_by_one == pytest.approx(TS_S, abs=1e-12)
    rng = random.Random(7)
    for trial in range(50):
        batches = [1] + [rng.randint(1, 8) for _ in range(60)]   # a loaded host: 1..8 samples per read
        obs = _observed(stamps, batches)
        assert compensate.sample_interval_s(obs) == pytest.approx(TS_S, abs=1e-12), (trial, batches[:10])


def test_a_lost_sample_lengthens_the_interval_and_too_few_give_none():
    stamps = [i * TS_S for i in range(40) if i % 5 != 3]         # 20 % lost: a correction every 25 ms on average
    got = compensate.sample_interval_s(_observed(stamps, [1] * len(stamps)))
    assert got == pytest.approx((stamps[-1] - stamps[1]) / (len(stamps) - 2))
    assert 0.024 < got < 0.026
    few = [(1, 0.0), (2, 0.02), (3, 0.04), (4, 0.06), (5, 0.08), (6, 0.10)]
    assert compensate.sample_interval_s(few) is None                      # 4 samples after the first observation
    assert compensate.sample_interval_s(few + [(7, 0.12)]) == pytest.approx(TS_S)
    assert compensate.sample_interval_s([(1, 5.0), (2, 5.0), (9, 5.0)]) is None   # a clock that does not move on
    assert compensate.sample_interval_s([]) is None


class BurstRelay:
    """UDP between a vehicle (udpout: talks first) and `quadlink fly` (udpin): the vehicle's datagrams are held and
    released together every period_s, in order; fly's go back at once. Every read of fly's then holds a burst."""

    def __init__(self, fly_port: int, period_s: float):
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.fly_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.fly_side.bind(("127.0.0.1", 0))
        self.port = self.vehicle_side.getsockname()[1]
        self.fly_addr, self.period_s = ("127.0.0.1", fly_port), period_s
        self.vehicle_addr = None
        self.held: list = []
        self.bursts = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join(2)
        self.vehicle_side.close()
        self.fly_side.close()

    def _run(self):
        t_next = time.monotonic() + self.period_s
        while not self._stop.is_set():
            r, _, _ = select.select([self.vehicle_side, self.fly_side], [], [], max(0.0, t_next - time.monotonic()))
            for s in r:
                data, addr = s.recvfrom(65535)
                if s is self.vehicle_side:
                    self.vehicle_addr = addr
                    self.held.append(data)
                elif self.vehicle_addr is not None:
                    self.vehicle_side.sendto(data, self.vehicle_addr)
            if time.monotonic() >= t_next:
                for data in self.held:
                    self.fly_side.sendto(data, self.fly_addr)
                self.bursts += bool(self.held)
                self.held = []
                t_next += self.period_s


def _measured_ms(tmp: Path, clock: str, *, relay_period_s=None, timeout_s=60.0) -> float:
    """The interval `quadlink fly` says it measured (its z-loop line), against a real-time bundled PX4 at 50 Hz."""
    fl = Flight(tmp, "px4", "attitude", lockstep=False,
                fly_extra=("--telemetry-hz", "50", "--clock", clock, "--heartbeat-timeout", "30"))
    relay = None
    if relay_period_s is not None:
        relay = BurstRelay(fl.port, relay_period_s).__enter__()
        fl.vargv = [a.replace(f"udpout:127.0.0.1:{fl.port}", f"udpout:127.0.0.1:{relay.port}") for a in fl.vargv]
    try:
        with fl:
            assert fl.err.wait_for("telemetry every", timeout_s) is not None, fl.err.text()[-2000:]
            said = [SAID.search(line) for _, line in fl.err.lines]
            if relay is not None:
                assert relay.bursts >= 10
            return float(next(m for m in said if m).group(1))
    finally:
        if relay is not None:
            relay.__exit__(None, None, None)


@pytest.mark.parametrize("clock", ["auto", "wall"])     # the bundled vehicle's clock probe / a real vehicle's probe
def test_reads_in_bursts_measure_the_link_not_the_reads(tmp_path, clock):
    # 100 ms bursts: five 50 Hz samples per read. The newest-per-read figure of a1501e3 was the burst period.
    assert _measured_ms(tmp_path, clock, relay_period_s=0.1) == pytest.approx(TS_S * 1e3, abs=0.5)


def test_a_cpu_hog_on_both_cores_does_not_move_the_interval(tmp_path):
    quiet = _measured_ms(tmp_path / "quiet", "wall")
    hogs = [start_process([PYTHON, "-c", "while True: pass"], stdout=subprocess.DEVNULL) for _ in range(2)]
    try:
        time.sleep(0.5)
        loaded = _measured_ms(tmp_path / "hog", "wall", timeout_s=120.0)
    finally:
        for h in hogs:
            stop_process(h)
    assert quiet == pytest.approx(TS_S * 1e3, abs=0.5)
    assert loaded == pytest.approx(quiet, abs=0.5)
