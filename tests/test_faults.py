"""Faults with real processes on 127.0.0.1: kill -9 of either side mid-flight, restart of the controller,
a flight through the impairment relay, lost COMMAND_ACKs (hostile datagrams: tests/test_faults_fuzz.py).

The process helpers (VehicleProc, FlyProc, Gcs, start_pair, the procs fixture) are in faultkit.py.
"""

from __future__ import annotations

import math
import os
import re
import signal
import time
from pathlib import Path

import pytest
from faultkit import (PX4_OFFBOARD, SUMMARY_RE, FlyProc, Gcs, VehicleProc, ned_target, procs,  # noqa: F401 (fixture)
                      start_pair, wait_text)
from quadlink.link import MavConnection

HOVER = (0.0, 0.0, 3.0)


# ---------------------------------------------------------------------- kill -9
def test_vehicle_killed_controller_fails_safe_within_its_timeout(tmp_path, procs):
    fly, veh, gcs = start_pair(tmp_path, procs, fly_args=["--target", *HOVER, "--hold", "30", "--no-land"],
                               report=False)
    fly.wait_for(r"step -> hold", 30.0)
    t_kill = time.monotonic()
    veh.kill9()
    t_notice = wait_text(fly, r"ABORT: telemetry stale", 5.0)
    rc = fly.wait(10.0)
    t_exit = time.monotonic()
    notice, exit_s = t_notice - t_kill, t_exit - t_kill
    print(f"vehicle kill -9: fly noticed after {notice:.3f} s, exited {rc} after {exit_s:.3f} s")
    assert rc != 0 and "telemetry stale" in fly.text()
    assert notice <= 0.5 + 0.35, notice            # --stale-s 0.5 (default) + log poll + a loaded 2-core CI box
    assert exit_s <= notice + 4.0, exit_s          # one best-effort land request, then exit


# Judged partly on wall time (kill -> failsafe <= 1.4 s): `realtime`. In the parallel part of a clean-clone .ci/run at
# load ~12 (session 14) the vehicle's own loop slipped and left OFFBOARD 1.96 s after the kill (its vehicle-time gap
# was within COM_OF_LOSS_T + 0.25 s, as asserted).
@pytest.mark.realtime
def test_controller_killed_vehicle_fails_safe_within_com_of_loss_t(tmp_path, procs):
    fly, veh, gcs = start_pair(tmp_path, procs, fly_args=["--target", *HOVER, "--hold", "30", "--no-land"],
                               report=False)
    fly.wait_for(r"step -> hold", 30.0)
    gcs.pump(1.0)
    assert gcs.custom_mode == PX4_OFFBOARD and gcs.armed
    z_hold = gcs.pos[2]
    t_kill = time.monotonic()
    os.kill(fly.p.pid, signal.SIGKILL)
    assert gcs.pump(3.0, until=lambda: gcs.custom_mode != PX4_OFFBOARD)
    t_fs = gcs.heartbeats[-1][0]
    dt = t_fs - t_kill
    main, sub = (gcs.custom_mode >> 16) & 0xFF, (gcs.custom_mode >> 24) & 0xFF
    zs = []
    gcs.pump(2.0, until=lambda: zs.append(gcs.pos[2]) and False)
    drop = max(z - z_hold for z in zs)             # NED: down is +
    print(f"controller kill -9: vehicle left OFFBOARD after {dt:.3f} s for main {main} sub {sub}; "
          f"largest drop in the next 2 s {drop:.3f} m; armed {gcs.armed}")
    # COM_OF_LOSS_T = 1.0 s (PX4 default), judged in vehicle time from the last setpoint the vehicle got: on a loaded
    # machine quadlink may have sent its last one well before the kill (kill -> failsafe 0.78 s in one CI at load 13)
    gap = float(re.search(r"last setpoint ([0-9.]+) s of vehicle time before the failsafe", veh.text()).group(1))
    assert 1.0 < gap <= 1.0 + 0.25, gap            # the first control tick past the timeout (+ a stalled vehicle loop)
    assert dt <= 1.0 + 0.4, dt                     # and from the kill, wall time: the timeout + scheduling slack
    assert (main, sub) == (4, 3) and gcs.armed     # COM_OBL_RC_ACT 0 -> hold position (AUTO.LOITER)
    assert "offboard setpoints lost" in veh.text()
    assert drop < 1.0, drop


def test_invalid_setpoints_keep_nothing_alive_last_valid_holds_until_failsafe(tmp_path, procs):
    """After the controller dies, a sender with its ids streams only invalid setpoints (NaN quaternion, thrust
    1.5, |q| = 2, impossible type_mask): each is rejected with a reason and counted, none is proof of life, so
    the last valid setpoint holds and the offboard-loss failsafe still fires at COM_OF_LOSS_T."""
    fly, veh, gcs = start_pair(tmp_path, procs, fly_args=["--target", *HOVER, "--hold", "30", "--no-land"],
                               report=False)
    fly.wait_for(r"step -> hold", 30.0)
    gcs.pump(0.5)
    spoof = MavConnection(f"udpout:127.0.0.1:{veh.local_ports[0]}", 245, 191)
    bad = [spoof.mav.set_attitude_target_encode(0, 1, 1, 7, [float("nan"), 0, 0, 0], 0, 0, 0, 0.5),
           spoof.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 1.5),
           spoof.mav.set_attitude_target_encode(0, 1, 1, 7, [2, 0, 0, 0], 0, 0, 0, 0.5),
           spoof.mav.set_attitude_target_encode(0, 1, 1, 128 | 7, [1, 0, 0, 0], 0, 0, 0, 0.5)]
    n = 0
    try:
        os.kill(fly.p.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        while gcs.custom_mode == PX4_OFFBOARD and time.monotonic() - t_kill < 3.0:
            spoof.send(bad[n % len(bad)])
            n += 1
            gcs.pump(0.004)
        dt = gcs.heartbeats[-1][0] - t_kill
    finally:
        spoof.close()
    veh.stop()
    s = veh.summary()
    text = veh.text()
    print(f"invalid stream: {n} invalid setpoints, vehicle left OFFBOARD {dt:.3f} s after the kill; {s}")
    assert 0.9 <= dt <= 1.4, dt
    assert s["setpoints_rejected"] >= 0.9 * n, (n, s)
    for reason in ("quaternion not finite", "outside [0, 1]", "not unit length", "neither attitude nor body rates"):
        assert reason in text, reason


# ---------------------------------------------------------------------- impaired link
# A real-time flight judged on what arrives in time (20 % lost, 20 ms late): `realtime`, so `make test` flies it
# alone at a raised priority. In the parallel part it failed at load ~11 with its gains untouched (936 ticks
# missed; docs/flying-real-vehicles.md 11, the slow link) and in session 9's side-by-side CI at load ~15.
@pytest.mark.realtime
def test_paper_step_converges_through_20pct_loss_and_20ms_delay(tmp_path, procs):
    from testkit.impair import Relay
    relays = []

    def via(fly_port):
        r = Relay(("127.0.0.1", fly_port), loss_pct=20.0, delay_ms=20.0, seed=5).start()
        relays.append(r)
        return r.listen_address[1]

    try:
        fly, veh, gcs = start_pair(tmp_path, procs, via=via,
                                   # the RTT guard off: the 40 ms added round trip plus a loaded machine's
                                   # scheduling can pass its 150 ms limit; the guard has its own tests
                                   fly_args=["--target", "10", "10", "10", "--hold", "2.5", "--no-land",
                                             "--max-rtt-ms", "0"])
        rc = fly.wait(60.0)
    finally:
        stats = [r.stop() for r in relays]
    text = fly.text()
    st = stats[0]
    assert rc == 0 and "step -> hold" in text, text[-3000:]
    m = fly.metrics()
    print(f"20 %/20 ms: fly exit {rc}; relay up {st['up']} down {st['down']}; settling "
          f"{[m[a]['settling_time_s'] for a in 'xyz']}")
    assert rc == 0 and "step -> hold" in text, text[-3000:]
    for d in ("up", "down"):
        frac = st[d]["dropped"] / st[d]["received"]
        assert abs(frac - 0.20) < 0.03, (d, st[d])            # the link really was that bad
    assert all(m[a]["settling_time_s"] is not None and m[a]["settling_time_s"] < 10.0 for a in "xyz"), m


# ---------------------------------------------------------------------- restart of the controller
# Documented bound (docs/reliability.md): the commanded normalized thrust (SET_ATTITUDE_TARGET.thrust, hover
# ~0.50 on the bundled vehicle) changes by at most this much between consecutive setpoints across a restart.
THRUST_STEP_BOUND = 0.15


def setpoint_thrusts(tlog: Path):
    """[(vehicle time s, thrust)] of every SET_ATTITUDE_TARGET the vehicle received (its --tlog)."""
    from pymavlink import mavutil
    m = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    out = []
    while True:
        msg = m.recv_match(type="SET_ATTITUDE_TARGET")
        if msg is None:
            return out
        if msg.get_srcSystem() == 245:
            out.append((msg._timestamp, msg.thrust))


# Judged on the thrust steps of a controller whose ticks follow the wall clock: `realtime` (run alone at the real-time
# part's priority). In the parallel part of a clean-clone .ci/run at load 7 the second controller's first 2 s had a
# 0.191 step (bound 0.15; its first setpoint 0.0001 from the first's last), session 13; traced in session 14 to the
# prediction with setpoints the LOITER vehicle did not fly (docs/testing.md; the slow-link flight below).
@pytest.mark.realtime
def test_restarted_controller_takes_over_without_a_thrust_jump(tmp_path, procs):
    tlog = tmp_path / "vehicle.tlog"
    fly, veh, gcs = start_pair(tmp_path, procs, veh_args=["--tlog", tlog], report=False,
                               fly_args=["--target", *HOVER, "--hold", "60", "--no-land"])
    fly.wait_for(r"step -> hold", 30.0)
    gcs.pump(1.0)
    hover = gcs.pos
    os.kill(fly.p.pid, signal.SIGKILL)
    fly.p.wait(5)
    t_kill = time.monotonic()
    fly2 = FlyProc(tmp_path, fly.port, "--resume", "--target", 0, 0, 0, "--hold", 3, "--no-land", name="fly2",
                   report=False)
    procs.append(fly2)
    devs = []
    rc = None
    while time.monotonic() - t_kill < 30:
        gcs.pump(0.05)
        devs.append(math.dist(gcs.pos, hover))
        if fly2.p.poll() is not None:
            rc = fly2.p.returncode
            break
    text = fly2.text()
    assert rc == 0, text[-3000:]
    assert "resume: taking over" in text and "offboard -> step" in text and "-> arm" not in text
    veh.stop()
    sp = setpoint_thrusts(tlog)
    gaps = [(b[0] - a[0], i) for i, (a, b) in enumerate(zip(sp, sp[1:]))]
    gap, i = max(gaps)                       # the restart: the one long silence in the setpoint stream
    a_last, b = sp[i][1], [th for t, th in sp[i + 1:] if t - sp[i + 1][0] <= 2.0]
    steps_b = [abs(y - x) for x, y in zip(b, b[1:])]
    steady_a = max(abs(y[1] - x[1]) for x, y in zip(sp[i - 250:i], sp[i - 249:i + 1]))
    print(f"restart: {gap:.2f} s without setpoints; thrust: first controller's last {a_last:.4f}, second's first "
          f"{b[0]:.4f} (step {abs(b[0] - a_last):.4f}), largest step in the second's first 2 s {max(steps_b):.4f}, "
          f"first controller's steady hover steps <= {steady_a:.4f}; largest position deviation {max(devs):.3f} m")
    # B comes back before COM_OF_LOSS_T (1 s: the vehicle never left OFFBOARD, B simply continues the stream)
    # or after it (the vehicle held by itself in AUTO.LOITER; B streams 1 s, then asks for OFFBOARD again)
    # the gap is a second quadlink process starting, connecting and resuming: seconds of wall time that a loaded
    # machine stretches (5.9 s seen with two suites on 2 cores), so the bound only says it came back at all
    assert 0.2 <= gap < 20.0, gap
    assert (gap > 1.0) == ("offboard setpoints lost" in veh.text()), (gap, veh.text())
    assert abs(b[0] - a_last) <= THRUST_STEP_BOUND and max(steps_b) <= THRUST_STEP_BOUND
    assert max(devs) < 1.0, max(devs)


# Judged on the thrust of controllers ticking on the wall clock behind a 40 ms each-way relay: realtime.
@pytest.mark.realtime
def test_a_controller_resumed_over_a_slow_link_streams_a_steady_hold_and_takes_over_smoothly(tmp_path, procs):
    """80 ms round trip, the first controller killed in the hold, the vehicle in AUTO.LOITER for 1.5 s, a second one
    resumes: while it streams beside LOITER (not flown: predict.py coasts, the controller restarts every tick) its
    setpoint is the hold it starts with, and after the switch its thrust steps stay small. Before (session 14): 0.12-0.20
    per tick in the stream (its own commands fed back through the prediction) and after it; a fresh flight on that link
    0.17-0.35 (the z slope did not count the round trip; docs/offboard-loop.md 10.3)."""
    from testkit.impair import Relay
    relays = []

    def via(fly_port):
        r = Relay(("127.0.0.1", fly_port), seed=5).start()
        r.set_impairment(delay_ms=40.0)
        relays.append(r)
        return r.listen_address[1]

    tlog = tmp_path / "vehicle.tlog"
    try:
        fly, veh, gcs = start_pair(tmp_path, procs, veh_args=["--tlog", tlog], report=False, via=via,
                                   fly_args=["--target", *HOVER, "--hold", "60", "--no-land"])
        fly.wait_for(r"step -> hold", 40.0)
        gcs.pump(1.0)
        os.kill(fly.p.pid, signal.SIGKILL)
        fly.p.wait(5)
        assert gcs.pump(5.0, until=lambda: gcs.custom_mode not in (PX4_OFFBOARD, None))     # COM_OF_LOSS_T: LOITER
        gcs.pump(0.5)
        fly2 = FlyProc(tmp_path, fly.port, "--resume", "--target", 0, 0, 0, "--hold", 3, "--no-land", name="fly2",
                       report=False)
        procs.append(fly2)
        rc = fly2.wait(40.0)
        text = fly2.text()
        assert rc == 0, text[-3000:]
        assert "round trip" in text and "stream -> offboard" in text, text[-3000:]
        veh.stop()
    finally:
        for r in relays:
            r.stop()
    sp = setpoint_thrusts(tlog)
    gap, i = max((b[0] - a[0], i) for i, (a, b) in enumerate(zip(sp, sp[1:])))
    b = sp[i + 1:]
    first = [abs(y[1] - x[1]) for x, y in zip(b, b[1:]) if y[0] - b[0][0] <= 0.9]        # the stream: >= 1 s
    after = [abs(y[1] - x[1]) for x, y in zip(b, b[1:]) if 0.9 < y[0] - b[0][0] <= 3.0]
    hold_a = [abs(y[1] - x[1]) for x, y in zip(sp[i - 250:i], sp[i - 249:i + 1])]     # the first one's last 1 s
    print(f"resumed over 40 ms each way: gap {gap:.2f} s; thrust steps: stream {max(first):.4f}, then {max(after):.4f}; "
          f"the first controller's hold {max(hold_a):.4f}")
    # measured at 48b575b: 0.0000 / 0.0098 / 0.0124; at bd7b79a: 0.177 / 0.168 / 0.177
    assert gap > 1.0 and len(first) > 100 and len(after) > 100
    assert max(first) <= 0.02, max(first)
    assert max(after) <= 0.06 and max(hold_a) <= 0.06, (max(after), max(hold_a))


# A real-time flight on the wall clock: `realtime` (session 16's clean-clone pair, load 12-14: fly's tick-rate watchdog aborted at 97 of
# 250 ticks/s before the link was slowed).
@pytest.mark.realtime
def test_link_too_slow_mid_flight_fails_safe(tmp_path, procs):
    """The round trip grows to 400 ms in the hold: fly's link guard aborts and the vehicle lands or holds."""
    from testkit.impair import Relay
    relays = []

    def via(fly_port):
        r = Relay(("127.0.0.1", fly_port), seed=3).start()
        relays.append(r)
        return r.listen_address[1]

    try:
        fly, veh, gcs = start_pair(tmp_path, procs, via=via, report=False,
                                   fly_args=["--target", *HOVER, "--hold", "30", "--no-land"])
        fly.wait_for(r"step -> hold", 30.0)
        gcs.pump(0.5)
        hover = gcs.pos
        t_slow = time.monotonic()
        # the delay ramps up to 200 ms each way in 50 ms steps: a step of 200 ms at once stops the telemetry for
        # 200 ms, and on a loaded machine (CI, load ~17) that gap plus scheduling reached the 0.5 s staleness limit
        # before the round-trip guard under test had its samples (fly then aborted for "telemetry stale")
        for delay_ms in (50.0, 100.0, 150.0, 200.0):
            relays[0].set_impairment(delay_ms=delay_ms)
            time.sleep(0.1)
        t_abort = wait_text(fly, r"ABORT: link too slow", 10.0)
        devs = []
        assert gcs.pump(8.0, until=lambda: devs.append(math.dist(gcs.pos, hover)) or
                        gcs.custom_mode not in (PX4_OFFBOARD, None))
        t_safe = gcs.heartbeats[-1][0]
        hdev = []                                   # afterwards: horizontal only (LAND descends)
        gcs.pump(2.0, until=lambda: hdev.append(math.dist(gcs.pos[:2], hover[:2])) and False)
        rc = fly.wait(15.0)
    finally:
        for r in relays:
            r.stop()
    main, sub = (gcs.custom_mode >> 16) & 0xFF, (gcs.custom_mode >> 24) & 0xFF
    print(f"slow link: fly aborted {t_abort - t_slow:.2f} s after the delay rose to 200 ms each way, vehicle in "
          f"main {main} sub {sub} {t_safe - t_abort:.2f} s after that; max deviation {max(devs):.3f} m until "
          f"then, {max(hdev):.3f} m horizontally in the next 2 s; exit {rc}")
    assert rc != 0 and "link too slow" in fly.text()
    assert t_abort - t_slow < 4.0
    assert (main, sub) in ((4, 6), (4, 3))          # AUTO.LAND (fly's request) or AUTO.LOITER (offboard loss)
    assert max(devs) < 1.5 and max(hdev) < 1.0, (max(devs), max(hdev))


# ---------------------------------------------------------------------- lost COMMAND_ACKs
def strip_command_acks(commands, stripped: dict):
    """A Relay frame_filter: remove every COMMAND_ACK (MAVLink 1 or 2, signed or not) whose command is in
    `commands` from a datagram, keeping the other frames of it; stripped[command] counts them."""
    def filt(_direction, data: bytes):
        out, i = bytearray(), 0
        while i < len(data):
            if data[i] == 0xFD and i + 10 <= len(data):
                n = 10 + data[i + 1] + 2 + (13 if data[i + 2] & 1 else 0)
                msgid, payload = int.from_bytes(data[i + 7:i + 10], "little"), i + 10
            elif data[i] == 0xFE and i + 6 <= len(data):
                n, msgid, payload = 6 + data[i + 1] + 2, data[i + 5], i + 6
            else:
                return bytes(out) + data[i:]        # not a frame start: pass the rest on untouched
            frame = data[i:i + n]
            # COMMAND_ACK's payload starts with the uint16 command (MAVLink 2 may truncate trailing zeros only)
            cmd = int.from_bytes(data[payload:payload + 2], "little") if msgid == 77 else None
            if cmd in commands:
                stripped[cmd] = stripped.get(cmd, 0) + 1
            else:
                out += frame
            i += n
        return bytes(out)
    return filt


def test_arm_and_mode_change_count_when_the_heartbeat_shows_them_and_every_ack_is_lost(tmp_path, procs):
    """Every COMMAND_ACK for arm/disarm (400) and set mode (176) is lost on the way to quadlink; the vehicle
    did arm and switch mode, which its HEARTBEAT shows. fly goes on from the HEARTBEAT (as it waits for it
    anyway) instead of aborting an armed vehicle's flight with 'no COMMAND_ACK after 4 tries'."""
    from testkit.impair import Relay
    relays, stripped = [], {}

    def via(fly_port):
        r = Relay(("127.0.0.1", fly_port), frame_filter=strip_command_acks({400, 176}, stripped)).start()
        relays.append(r)
        return r.listen_address[1]

    try:
        fly, veh, _ = start_pair(tmp_path, procs, via=via, gcs=False, report=False, veh_args=["--lockstep"],
                                 fly_args=["--target", "1", "0", "1", "--hold", "0.5", "--stale-s", "3"])
        rc = fly.wait(90.0)
    finally:
        stats = [r.stop() for r in relays]
    text = fly.text()
    assert rc == 0, text[-3000:]
    assert stripped.get(400, 0) >= 2 and stripped.get(176, 0) >= 1, (stripped, stats)   # arm + disarm, mode
    assert re.search(r"arm: no COMMAND_ACK after \d+ tries, but the HEARTBEAT shows it done", text), text[-3000:]
    assert re.search(r"set mode \S+: no COMMAND_ACK after \d+ tries, but the HEARTBEAT shows it done", text), \
        text[-3000:]
    assert "disarm: no COMMAND_ACK" in text and "landed at" in text, text[-3000:]
