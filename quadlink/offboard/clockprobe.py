"""Which clock a flight against the bundled simulator ticks on (compensate.choose_clock): its frames or the wall.

Before our first setpoint a *lockstep* sim_vehicle holds its time at 0 and sends nothing new but a once-a-second
re-send (sim_vehicle/lockstep.py, step 4); a real-time one streams; a free-running speed-up streams faster than the
wall. The probe watches the samples for LOCKSTEP_PROBE_S of wall time:

* at most one new vehicle time, the vehicle's time still at its first frame (<= LOCKSTEP_T0_S): lockstep -> frames,
  one tick per frame;
* at most one new vehicle time, but the vehicle's time had moved past its first frame before the probe: a real-time
  vehicle whose samples were held up (a relay that forwards in bursts, starved on a busy host: one such CI run saw no
  burst in 0.3 s, took a real-time vehicle for a lockstep one and diverged), or a lockstep vehicle that a controller
  flew before -> probe on, up to LOCKSTEP_EXTEND_S, until a window of LOCKSTEP_PROBE_S after the first new sample, or
  until the same frame comes again (a waiting lockstep vehicle re-sends it once a second: lockstep);
* otherwise the vehicle-time / wall-time ratio (probe_ratio): above SPEEDUP_FRAMES -> frames, else wall.
"""
from __future__ import annotations

SPEEDUP_FRAMES = 1.2          # a bundled simulator running this much faster than real time is clocked by frames
LOCKSTEP_PROBE_S = 0.3        # no new sample for this long before our first setpoint = a lockstep vehicle
LOCKSTEP_EXTEND_S = 1.5       # ... unless its time moved: then probe on for up to this long [s, wall]
LOCKSTEP_T0_S = 0.25          # a lockstep vehicle waits at its first frame (one control period) [s, vehicle time]


def probe_ratio(samples) -> float:
    """Vehicle-time / wall-time ratio over a probe's (t_sample, wall arrival) pairs, from the least-delayed samples
    of its first and second half (the upper envelope of t - w, as clock.VehicleClock): on a loaded machine a sample
    that waited in a queue makes the plain (t_last - t_first) / wall of 0.3 s look like a speed-up of 1.3-1.6 and a
    real-time vehicle was clocked by frames (no stall recovery; issue 14 freezes: 3 of 64 matrix flights at load 10).
    A half without a prompt sample can only make the ratio look smaller (toward wall clocking, safe for any vehicle)."""
    if len(samples) < 4:
        return 1.0
    w_mid = 0.5 * (samples[0][1] + samples[-1][1])
    first = [s for s in samples if s[1] < w_mid]
    second = [s for s in samples if s[1] >= w_mid]
    if not first or not second:
        return 1.0
    a = max(first, key=lambda s: s[0] - s[1])
    b = max(second, key=lambda s: s[0] - s[1])
    dw = b[1] - a[1]
    return (b[0] - a[0]) / dw if dw > 0.05 else 1.0


def probe_bundled(f) -> tuple[str, bool, list]:
    """(mode 'frames' | 'wall', lockstep, counts): counts are the (tel.n_samples, tel.t_s) observations the probe made
    (for compensate.sample_interval_s). f: a Flight (its tel, clock and _spin)."""
    tel = f.tel
    n0, t_before = tel.n_samples, tel.t_s
    seen: list = []                    # (t_sample, wall arrival) of the probe's samples, one per vehicle time
    counts: list = []
    first_new: list = []               # wall time of the probe's first new sample

    def observe():
        if tel.n_samples > n0 and (not seen or seen[-1][0] != tel.t_s):
            seen.append((tel.t_s, tel.rx_wall))
            counts.append((tel.n_samples, tel.t_s))
            if not first_new:
                first_new.append(f.clock())

    def spin(done, timeout_s):
        try:
            f._spin(done, timeout_s, "probe the vehicle's clock")
        except Exception:              # noqa: BLE001 - what was seen decides
            pass

    t_end = f.clock() + LOCKSTEP_PROBE_S
    spin(lambda: (observe(), f.clock() >= t_end)[1], LOCKSTEP_PROBE_S + 1.0)
    if len(seen) <= 1 and t_before > LOCKSTEP_T0_S:
        t_give_up = f.clock() + LOCKSTEP_EXTEND_S

        def extended():
            observe()
            now = f.clock()
            resent = len(seen) == 1 and seen[0][0] == t_before          # a waiting lockstep vehicle's re-send
            return (now >= t_give_up or resent
                    or (len(seen) > 1 and now >= first_new[0] + LOCKSTEP_PROBE_S))
        spin(extended, LOCKSTEP_EXTEND_S + 1.0)
    lockstep = len(seen) <= 1
    if lockstep or probe_ratio(seen) > SPEEDUP_FRAMES:
        return "frames", lockstep, counts
    return "wall", False, counts
