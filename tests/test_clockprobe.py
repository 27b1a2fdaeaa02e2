"""The bundled vehicle's clock probe (quadlink/offboard/clockprobe.py) on a scripted link: which clock it picks."""
from __future__ import annotations

import pytest

from quadlink.offboard.clockprobe import LOCKSTEP_EXTEND_S, probe_bundled


class _Tel:
    def __init__(self, t_s: float, n: int):
        self.t_s, self.n_samples, self.rx_wall = t_s, n, 0.0


class _Flight:
    """A Flight's clock, telemetry and _spin: samples (wall arrival, vehicle time) are handed over as the wall
    clock passes their arrival, 1 ms per pass of the loop."""

    def __init__(self, samples, t0_s=0.0, n0=1):
        self.now, self.tel, self.samples = 100.0, _Tel(t0_s, n0), sorted(samples)

    def clock(self):
        return self.now

    def _spin(self, done, timeout_s, what):
        start = self.now
        while True:
            if done():
                return True
            self.now += 0.001
            while self.samples and self.samples[0][0] <= self.now:
                w, t = self.samples.pop(0)
                self.tel.n_samples += 1
                self.tel.t_s, self.tel.rx_wall = t, w
            if self.now - start > timeout_s:
                raise RuntimeError(f"{what}: timeout")


def _stream(t0_s, period_s, n, *, wall0=100.0, burst_s=0.0, speed=1.0, gap_s=0.0):
    """n samples every period_s of vehicle time from t0_s; arriving speed x faster, in bursts of burst_s, after gap_s."""
    out = []
    for k in range(1, n + 1):
        w = wall0 + gap_s + k * period_s / speed
        if burst_s:
            w = wall0 + gap_s + burst_s * (1 + int((w - wall0 - gap_s) / burst_s))
        out.append((w, t0_s + k * period_s))
    return out


@pytest.mark.parametrize("t0_s", [0.0, 0.004, 0.1])       # its first frame: one control period (250 .. 10 Hz)
def test_a_lockstep_vehicle_waiting_at_its_first_frame_is_clocked_by_frames(t0_s):
    f = _Flight([(100.2, t0_s)], t0_s=t0_s)       # ... and its once-a-second re-send of that frame
    mode, lockstep, _ = probe_bundled(f)
    assert (mode, lockstep) == ("frames", True)
    assert f.now - 100.0 < 0.35                # no extension: a lockstep flight does not wait for more


def test_a_real_time_stream_is_clocked_by_the_wall():
    f = _Flight(_stream(3.0, 0.02, 200), t0_s=3.0)
    mode, lockstep, counts = probe_bundled(f)
    assert (mode, lockstep) == ("wall", False) and len(counts) >= 10


def test_a_speed_up_is_clocked_by_frames_without_lockstep():
    f = _Flight(_stream(3.0, 0.004, 600, speed=3.0), t0_s=3.0)
    assert probe_bundled(f)[:2] == ("frames", False)


@pytest.mark.parametrize("gap_s", [0.35, 0.8, 1.2])
def test_a_real_time_vehicle_whose_samples_are_held_up_is_not_taken_for_lockstep(gap_s):
    # a relay forwarding 100 ms bursts, starved on a busy host: nothing for gap_s after the probe starts, although the
    # vehicle's time has moved (t = 3 s) without our setpoints -- only a lockstep vehicle waits at 0
    f = _Flight(_stream(3.0, 0.02, 200, burst_s=0.1, gap_s=gap_s), t0_s=3.0)
    mode, lockstep, _ = probe_bundled(f)
    assert (mode, lockstep) == ("wall", False)
    assert f.now - 100.0 <= gap_s + 0.1 + 0.3 + 0.01       # a probe window after the first burst, no longer


def test_a_lockstep_vehicle_flown_before_is_known_by_its_re_sent_frame():
    f = _Flight([(100.9, 7.0), (101.9, 7.0)], t0_s=7.0)   # waits at 7 s (its last controller left) and re-sends
    mode, lockstep, _ = probe_bundled(f)
    assert (mode, lockstep) == ("frames", True)
    assert f.now == pytest.approx(100.9, abs=0.01)        # decided at the re-send


def test_the_extension_gives_up():
    f = _Flight([], t0_s=3.0)                    # a vehicle whose time moved and then went silent
    assert probe_bundled(f)[:2] == ("frames", True)
    assert f.now - 100.0 == pytest.approx(0.3 + LOCKSTEP_EXTEND_S, abs=0.01)
