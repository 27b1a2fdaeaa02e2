"""The vehicle-clock gate of quadlink's telemetry (quadlink/offboard/timegate.py), in vehicle and wall time:
a reboot (the old clock stops, a new one from ~0 goes on, HEARTBEATs keep coming) is taken once confirmed; a
spoofer's clock interleaved with the genuine stream never is, whatever it claims. The process-level test with a
hostile sender beside a real sim-vehicle is tests/test_faults_clock.py."""
from __future__ import annotations

import pytest

from quadlink.core.model import Z
from quadlink.link import mavlink
from quadlink.offboard import timegate
from quadlink.offboard.telemetry import Telemetry

MAV = mavlink.MAVLink(None, 1, 1)


def _msg(m):
    m.pack(MAV)                      # fills the header (source ids 1/1)
    return m


def _pair(tel, t_ms, now, z=-2.0):
    tel.handle(_msg(MAV.attitude_encode(t_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)), now)
    tel.handle(_msg(MAV.local_position_ned_encode(t_ms, 0.0, 0.0, z, 0.0, 0.0, 0.0)), now)
    return tel.take_sample(now)


def _flying(t0_ms=10_000, n=500, period_s=0.004, speedup=1.0):
    """A Telemetry that has followed the vehicle for n samples (250 Hz, real time: 2 s, its clock ratio measured);
    returns (tel, next t_ms, next wall)."""
    tel = Telemetry(clock=lambda: 0.0)
    tel.handle(_msg(MAV.heartbeat_encode(2, 12, 1, 0, 3)), 0.0)
    t, w = t0_ms, 100.0
    for _ in range(n):
        assert _pair(tel, t, w)
        t, w = t + int(period_s * 1000), w + period_s / speedup
    return tel, t, w


def test_reboot_back_to_zero_is_taken_once_the_old_clock_stopped_and_a_heartbeat_came():
    tel, t, w = _flying()
    w += 2.0                                      # the vehicle reboots: 2 s of silence, then time from 0.2 s
    hb_at = w + 0.5
    t_new = 200
    taken_at, hb_sent = None, False
    while w < hb_at + 1.0:
        if not hb_sent and w >= hb_at:
            tel.handle(_msg(MAV.heartbeat_encode(2, 12, 1, 0, 3)), w)
            hb_sent = True
        if _pair(tel, t_new, w) and taken_at is None:
            taken_at = w
        t_new, w = t_new + 4, w + 0.004
    assert tel.time_resets == 1 and taken_at is not None
    assert hb_at <= taken_at <= hb_at + 0.01       # confirmed at the first sample after the heartbeat
    assert tel.t_s < 2.0 and tel.rejected_reasons["ATTITUDE time_boot_ms goes back"] > 0


@pytest.mark.parametrize("spoof_ms", [2 ** 32 - 1, 1500, 9_000, 12_000 + 60_000, 12_000 + 1_000, 12_000 + 100])
def test_a_spoofed_clock_interleaved_with_the_real_one_is_never_taken(spoof_ms):
    tel, t, w = _flying()
    for k in range(2000):                          # 8 s: spoofed samples (x3 the real rate) and heartbeats
        if k % 250 == 0:
            tel.handle(_msg(MAV.heartbeat_encode(2, 12, 1, 0, 3)), w)
        for j in range(3):
            _pair(tel, min(spoof_ms + k * 4 + j, 2 ** 32 - 1), w, z=0.0)
        assert _pair(tel, t, w + 0.001) and tel.t_s == t * 1e-3 and tel.state[Z] == pytest.approx(2.0)
        t, w = t + 4, w + 0.004
    assert tel.time_resets == 0 and tel.rejected >= 3 * 2000


def test_samples_after_a_stretch_we_could_not_read_are_taken_after_confirmation():
    """We were stopped 10 s and the socket buffer kept only the first second: the next sample is 9 s ahead of the
    last one although it arrived at once; it is the vehicle's clock (the old one never comes back)."""
    tel, t, w = _flying()
    t += 9_000
    w += 0.001
    n_refused = 0
    while not _pair(tel, t, w):
        n_refused += 1
        t, w = t + 4, w + 0.004
    assert tel.t_s == t * 1e-3 and 24 <= n_refused <= 26     # CONFIRM_AHEAD_S = 0.1 s of 4 ms samples
    assert tel.time_resets == 1


def test_the_clock_follows_a_simulator_faster_than_real_time():
    """Lockstep / speed-up: 100x real time, samples 40 us apart; then a 2 s link outage at 100x (200 s ahead)."""
    tel, t, w = _flying(n=26_000, speedup=100.0)
    t, w = t + 200_000, w + 2.0
    assert _pair(tel, t, w) and tel.rejected == 0
    assert timegate.MAX_CLOCK_RATIO >= 100


def test_position_stamped_off_the_attitude_clock_is_refused():
    tel, t, w = _flying()
    tel.handle(_msg(MAV.local_position_ned_encode(2 ** 32 - 1, 0, 0, 0, 0, 0, 0)), w)
    tel.handle(_msg(MAV.local_position_ned_encode(t - 4 - 2000, 0, 0, 0, 0, 0, 0)), w)    # older than the last
    assert tel.rejected_reasons == {"LOCAL_POSITION_NED time_boot_ms off the vehicle clock": 2}
    assert tel.pos_ms == t - 4
