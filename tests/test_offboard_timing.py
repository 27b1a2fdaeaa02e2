"""Unit tests of quadlink's control clock, latency compensation and inner-loop model (no sockets, no processes):
quadlink/offboard/clock.py, predict.py, inner.py."""
from __future__ import annotations

import math

import pytest

from quadlink.core.model import N_STATE, PHI, PSI, THETA, VX, VZ, X, Z
from quadlink.core.params import load_airframe
from quadlink.offboard import inner
from quadlink.offboard.clock import TickSchedule, TickWatchdog, VehicleClock
from quadlink.offboard.predict import Predictor
from zloop import z_loop_through_the_predictor


def _feed(clock, t0, w0, n, dt_v, dt_w, delay=lambda k: 0.0):
    for k in range(n):
        clock.observe(t0 + k * dt_v, w0 + k * dt_w + delay(k))


def test_vehicle_clock_follows_the_least_delayed_samples():
    c = VehicleClock()
    # real time, 250 Hz, a constant 3 ms delay plus an occasional 40 ms queue: the estimate is the 3 ms one
    _feed(c, 10.0, 100.0, 1000, 0.004, 0.004, lambda k: 0.003 + (0.04 if k % 7 == 0 else 0.0))
    assert c.ratio == 1.0
    assert c.now(100.0 + 999 * 0.004 + 0.003) == pytest.approx(10.0 + 999 * 0.004, abs=1e-6)
    # a sample that came out of a 0.3 s queue is recognised as old
    assert c.excess_age(10.0 + 999 * 0.004, 100.0 + 999 * 0.004 + 0.303) == pytest.approx(0.3, abs=1e-6)


def test_vehicle_clock_measures_a_speed_up():
    c = VehicleClock()
    _feed(c, 0.0, 0.0, 2000, 0.004, 0.001)             # vehicle time runs 4x wall time
    assert c.ratio == pytest.approx(4.0, rel=1e-6)
    assert c.now(2.0) == pytest.approx(8.0, abs=1e-6)


def test_vehicle_clock_ratio_survives_a_stall_of_this_process():
    """quadlink stopped for 0.6 s while a real-time vehicle streams at 250 Hz: on SIGCONT the 150 queued samples
    come out at once with the same wall stamp, then fresh ones arrive. The ratio stays 1 through the next spans
    (before the fix a span starting on a queued sample measured F ~1.5 and the clock ran 50 % fast for 1 s)."""
    c = VehicleClock()
    t, w = 0.0, 100.0
    for _ in range(200):                                 # 0.8 s of normal arrivals, 3 ms delay
        t += 0.004
        w += 0.004
        c.observe(t, w + 0.003)
    t_stop, w_resume = t, w + 0.6
    for k in range(150):                                 # the queue, read at w_resume
        c.observe(t_stop + (k + 1) * 0.004, w_resume)
    t, w = t_stop + 0.6, w_resume
    for _ in range(1000):                                # 4 s of fresh arrivals
        t += 0.004
        w += 0.004
        c.observe(t, w + 0.003)
        assert c.ratio == 1.0
        assert c.now(w + 0.003) == pytest.approx(t, abs=0.01)


def test_schedule_never_catches_up_after_a_stall():
    c = VehicleClock()
    _feed(c, 0.0, 0.0, 10, 0.004, 0.004)
    s = TickSchedule(250.0)
    s.restart(0.0)
    for k in range(10):
        s.started(k * 0.004, c)
    assert s.next_wall == pytest.approx(0.040)
    s.started(0.640, c)                                  # 0.6 s late: the 150 ticks missed are not made up
    assert s.missed == 150
    assert s.due_in(0.640) == pytest.approx(0.004 - (0.640 - 0.640), abs=0.004)
    assert s.next_wall > 0.640


def _ticks_against_arrivals(arrival_phase_s: float, n: int, arrivals_every: int = 1):
    """A 250 Hz schedule started at wall 0 against a real-time vehicle whose samples arrive at
    arrival_phase_s + k * 4 ms (every arrivals_every-th period): the sample ages at the ticks, last 50 ticks."""
    from quadlink.offboard.clock import ALIGN_LEAD_S, ALIGN_STEP_S
    c = VehicleClock()
    _feed(c, 0.0, arrival_phase_s, 10, 0.004, 0.004)
    s = TickSchedule(250.0)
    s.restart(0.0)
    last_rx, ages, starts = None, [], []
    k_arr = 0
    for _ in range(n):
        t_tick = s.next_wall
        while arrival_phase_s + k_arr * 0.004 * arrivals_every <= t_tick:   # samples that arrived before it
            last_rx = arrival_phase_s + k_arr * 0.004 * arrivals_every
            s.align(last_rx, c)
            k_arr += 1
        t_tick = s.next_wall
        s.started(t_tick, c)
        starts.append(t_tick)
        ages.append(t_tick - last_rx if last_rx is not None else None)
    steps = [abs((b - a) - 0.004) for a, b in zip(starts, starts[1:])]
    return ages[-50:], max(steps), ALIGN_LEAD_S, ALIGN_STEP_S


@pytest.mark.parametrize("phase_ms", [0.1, 1.0, 2.0, 3.5, 3.9])
def test_tick_phase_settles_just_after_the_samples(phase_ms):
    """Whatever the phase of the vehicle's stream, the ticks move (a bounded nudge per sample, the rate kept) to
    ALIGN_LEAD_S after the arrivals: the sample a tick acts on is ~0.3 ms old, not up to a period (clock.align)."""
    ages, max_step, lead, step = _ticks_against_arrivals(phase_ms * 1e-3, 600)
    assert all(a == pytest.approx(lead, abs=2e-5) for a in ages), ages[:5]
    assert max_step <= step + 1e-12                  # never more than ALIGN_STEP_S off one period per tick


def test_tick_phase_with_telemetry_slower_than_the_control_rate():
    """50 Hz samples against 250 Hz ticks: the tick after each sample comes ALIGN_LEAD_S after it."""
    ages, _, lead, _ = _ticks_against_arrivals(2.7e-3, 1500, arrivals_every=5)
    assert min(ages) == pytest.approx(lead, abs=2e-5)
    assert max(ages) == pytest.approx(lead + 0.016, abs=2e-5)     # four ticks later, the same sample


def test_watchdog_rides_out_a_stall_but_lands_a_starved_loop():
    w = TickWatchdog(250.0)
    t = 0.0
    for _ in range(250):                                 # 1 s at full rate
        t += 0.004
        assert w.tick(t) is None
    t += 0.6                                             # one 0.6 s stall
    assert w.tick(t) is None
    for _ in range(250):
        t += 0.004
        assert w.tick(t) is None
    why = None
    for _ in range(100):                                 # then 40 ticks/s for 2.5 s: lands
        t += 0.025
        why = why or w.tick(t)
    assert why and "cannot keep its rate" in why


def _hover(af):
    x = [0.0] * N_STATE
    return x, af.weight_N


def test_zero_horizon_returns_the_sample_unchanged():
    af = load_airframe()
    p = Predictor(inner.InnerResponse(), af.mass_kg, af.gravity_m_s2, "attitude")
    x, w = _hover(af)
    x[X], x[VX] = 1.25, 0.5
    p.record(0.0, (0.0, 0.0, 0.0), w)
    out = [None] * N_STATE
    assert p.propagate(x, 1.0, 1.0, out) == 0.0 and out == x


def test_prediction_at_hover_stays_and_coasts_at_constant_velocity():
    af = load_airframe()
    p = Predictor(inner.InnerResponse(), af.mass_kg, af.gravity_m_s2, "attitude")
    x, w = _hover(af)
    x[VX] = 2.0
    p.record(0.0, (0.0, 0.0, 0.0), w)
    out = [0.0] * N_STATE
    h = p.propagate(x, 0.0, 0.05, out)
    assert h == pytest.approx(0.05)
    assert out[X] == pytest.approx(0.1, abs=1e-9) and out[Z] == pytest.approx(0.0, abs=1e-9)
    assert out[VZ] == pytest.approx(0.0, abs=1e-9)


def test_setpoints_not_flown_are_not_predicted():
    """Before the vehicle is in our offboard mode (or in its own hold mode) it does not fly what we send: the
    prediction coasts on the measured velocities and rates, whatever the setpoints ask (flown=False), while the same
    history flown accelerates it (a strong climb and a pitch step)."""
    af = load_airframe()
    p = Predictor(inner.InnerResponse(tau_att_s=0.05, tau_rate_s=0.01), af.mass_kg, af.gravity_m_s2, "attitude")
    x, w = _hover(af)
    x[VX], x[VZ], x[3] = 1.0, -0.5, 0.2                  # moving, pitching at 0.2 rad/s
    p.record(0.0, (0.0, 0.3, 0.0), 2.0 * w)
    coast, flown = [0.0] * N_STATE, [0.0] * N_STATE
    assert p.propagate(x, 0.0, 0.08, coast, flown=False) == pytest.approx(0.08)
    p.propagate(x, 0.0, 0.08, flown)
    assert coast[X] == pytest.approx(0.08) and coast[Z] == pytest.approx(-0.04) and coast[THETA] == pytest.approx(0.016)
    assert coast[VX] == 1.0 and coast[VZ] == -0.5 and coast[3] == 0.2
    assert flown[VZ] > -0.5 + 0.5 * 9.81 * 0.08 * 0.5 and flown[THETA] > coast[THETA]


def test_prediction_follows_the_attitude_setpoint_through_the_inner_loop():
    """A pitch step through a first-order attitude response: after 3 time constants ~95 % of the step; the
    vehicle accelerates along +x (paper frame: theta > 0 tilts the thrust towards +x)."""
    af = load_airframe()
    r = inner.InnerResponse(tau_att_s=0.05, tau_rate_s=0.01)
    p = Predictor(r, af.mass_kg, af.gravity_m_s2, "attitude")
    x, w = _hover(af)
    p.record(0.0, (0.0, 0.2, 0.0), w)
    out = [0.0] * N_STATE
    p.propagate(x, 0.0, 0.15, out)
    assert 0.17 < out[THETA] < 0.2 and abs(out[PHI]) < 1e-12 and abs(out[PSI]) < 1e-12
    assert out[VX] > 0.0


def test_lagged_reference_delays_position_and_velocity_not_acceleration():
    class Ramp:
        def __init__(self):
            self.k = 0

        def reset(self, r, v=0.0):
            self.k = 0

        def step(self, target):
            self.k += 1
            return float(self.k), 10.0 * self.k, 100.0 * self.k

    lr = inner.LaggedReference(Ramp(), 0.012, 0.004, 1)          # 3 ticks
    lr.reset(0.0, 0.0)
    outs = [lr.step(1.0) for _ in range(6)]
    assert [o[0] for o in outs] == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]
    assert [o[2] for o in outs] == [100.0 * k for k in range(1, 7)]
    assert lr.lead_accel_m_s2 == 600.0


@pytest.mark.parametrize("lag_s", [0.1, 0.25, 0.4])
def test_bandwidth_scale_keeps_the_phase_margin(lag_s):
    a, k = 1.5, 2.0
    s = inner.bandwidth_scale(a, k, lag_s)
    kd, kp = s * (a + k), s * s * a * k
    wc = math.sqrt((kd * kd + math.sqrt(kd ** 4 + 4 * kp * kp)) / 2)
    pm = math.atan2(kd * wc, kp) - wc * lag_s
    assert s == 1.0 and pm >= inner.PHASE_MARGIN_RAD - 1e-9 or pm == pytest.approx(inner.PHASE_MARGIN_RAD, abs=1e-6)


@pytest.mark.parametrize("fac", [0.0, 0.5, 1.0])
def test_thrust_map_round_trip_and_hover(fac):
    af = load_airframe()
    tm = inner.ThrustMap(0.45, af.weight_N, fac)
    assert tm.force(0.45) == pytest.approx(af.weight_N)
    for u in (0.1, 0.3, 0.45, 0.8):
        assert tm.setpoint(tm.force(u)) == pytest.approx(u, abs=1e-12)


def test_hover_estimator_finds_a_wrong_hover_throttle():
    """The map believes hover is at 0.5; the vehicle really hovers at 0.6 (20 % less force per unit). Feeding
    the vertical speed a vehicle with that true scale would have, the estimate converges to 1/1.2."""
    af = load_airframe()
    tm = inner.ThrustMap(0.5, af.weight_N)
    est = inner.HoverEstimator(tm, af.mass_kg, af.gravity_m_s2)
    true_scale = 0.5 / 0.6
    vz, t, u = 0.0, 0.0, 0.55
    for _ in range(2000):
        est.command(u)
        force = true_scale * tm.force_max_N * u
        vz += (force / af.mass_kg - af.gravity_m_s2) * 0.004
        t += 0.004
        est.observe(t, vz, 1.0)
    assert tm.scale == pytest.approx(true_scale, rel=0.01)


def test_clock_probe_ratio_is_not_fooled_by_a_queue():
    """The 0.3 s probe that tells a sped-up bundled simulator (clocked by frames) from a real-time vehicle: on a
    loaded machine the probe's first samples came out of a 0.15 s queue, the plain span ratio read 1.5 and a
    real-time vehicle was clocked by frames (no stall recovery). The least-delayed samples give 1; a 3x speed-up
    still reads 3."""
    from quadlink.offboard.clockprobe import SPEEDUP_FRAMES, probe_ratio
    queued = [(10.0 + k * 0.004, 100.15) for k in range(38)]                  # 0.15 s of samples, read at once
    fresh = [(10.152 + k * 0.004, 100.152 + k * 0.004 + 0.002) for k in range(37)]
    samples = queued + fresh
    naive = (samples[-1][0] - samples[0][0]) / (samples[-1][1] - samples[0][1])
    assert naive > SPEEDUP_FRAMES                                             # what fooled the old probe
    assert probe_ratio(samples) == pytest.approx(1.0, abs=0.05)
    sped = [(3.0 * k * 0.004, k * 0.004 + (0.03 if k % 5 == 0 else 0.001)) for k in range(75)]
    assert probe_ratio(sped) == pytest.approx(3.0, rel=0.05)
    assert probe_ratio(samples[:3]) == 1.0                                    # too few: real time (wall)


@pytest.mark.parametrize("rtt_s", [0.04, 0.08])
def test_the_predictor_bridges_a_round_trip_at_the_lockstep_z_slope(rtt_s):
    """A Smith predictor with the plant's own model takes the round trip out of the loop: robust_inner's z slope
    (92 /s) settles and stays smooth behind 40 / 80 ms, where the same slope without prediction diverges. With the
    thrust state at the sample taken as one past setpoint (the former predict.py) this loop diverged at 40 ms."""
    rms, vz_tail = z_loop_through_the_predictor(92.0, rtt_s)
    assert rms < 1e-3 and vz_tail < 1e-3, (rms, vz_tail)       # [N], [m/s]; the former: 4e7 N, 2e5 N


def test_reads_after_a_stop_are_stamped_after_it():
    """A SIGSTOP between the loop's arrival stamp and its drain of the socket (the drain then reads what queued during
    the stop): those messages are stamped after the reads, never with the time before the stop -- stamped before,
    they looked 0.6 s younger than they were and the vehicle clock ran ahead by the stop (loop._iterate, STAMP_SLIP_S)."""
    from types import SimpleNamespace

    from quadlink.offboard import loop

    clock = [100.0]
    queued = [[SimpleNamespace(_header=SimpleNamespace(msgId=999))],
              [SimpleNamespace(_header=SimpleNamespace(msgId=999))]]

    def poll(wait_s):
        if len(queued) == 1:
            clock[0] += 0.6                      # stopped here: the rest of the drain comes 0.6 s later
        return queued.pop(0) if queued else []

    stamps = []
    tel = SimpleNamespace(handle=lambda m, now: stamps.append(now), take_sample=lambda now: False, target_system=1)
    f = SimpleNamespace(tel=tel, conn=SimpleNamespace(poll=poll), _backlog=None, _select_fd=3, wall_clocked=True,
                        streaming=False, clock=lambda: clock[0], _readable=lambda w: True, _next_heartbeat=math.inf,
                        cmds=None, params=None, guard=None, phase="hold",
                        sources=SimpleNamespace(note=lambda *a: None, conflict=None), check_stale=False, intr=None,
                        in_control=False)
    loop.EventLoop._iterate(f, 0.01)
    assert len(stamps) == 2 and min(stamps) >= 100.6, stamps
