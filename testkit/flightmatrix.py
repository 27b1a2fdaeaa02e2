"""One case of the flight matrix (issue 14 "What it must show"): a vehicle, an output, a step, a condition;
flown by two real processes (`sim_vehicle`, `quadlink fly`) over loopback UDP, judged against the offline
closed loop of the same step. Used by bench/matrix.py (the whole matrix, a table) and tests/test_fly_matrix.py
(a representative subset in CI).

Conditions
    nominal     lockstep vehicle (the vehicle's frame is the clock: fast, and judged in vehicle time)
    slow        real time, telemetry asked at 50 Hz, 20 ms added each way by testkit.impair
    slow:HZ[+MS] the same at HZ Hz telemetry and MS ms each way (slow = slow:50+20; issue 14: "30-100 Hz")
    stall:S@F   real time; quadlink is frozen (SIGSTOP) for S seconds starting F x the offline settling time
                after the step starts, then SIGCONT
Judgement (`judge`, testkit/flightjudge.py; the case and its outcome: testkit/flightcase.py)
    overshoot <= 5 % on every axis that moves (|step| >= 0.5 m), settling <= ratio x the offline settling of the
    same step (axes that move), exit 0 (landed and disarmed), and for stalls: every flown point from the step
    start to the end within 1 m of the target path, the path the same case flies *without* the freeze (its
    lockstep nominal flight, as a curve; flown once per case and cached). The distance to the offline
    trajectory is reported too (`path_dev_offline_m`), but it is no freeze figure: undisturbed flights through
    an autopilot's inner loop already differ from the offline curve by up to ~1.1 m (ArduPilot, 10 m step).
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from quadlink import autopilots, outputs
from testkit.flightcase import (MOVING_M, STEPS_NED, Case, Outcome, is_freeze, is_lockstep,  # noqa: F401 (re-exported)
                                parse_step, start_height)
from testkit.flightjudge import flown_gains, judge, offline, offline_own, path_deviation, row  # noqa: F401 (re-exported)

ROOT = Path(__file__).resolve().parents[1]
FAST_LAND = {"px4": ("--param", "MPC_LAND_SPEED=3", "--param", "COM_DISARM_LAND=0.5"),
             "ardupilot": ("--param", "LAND_SPEED=300")}


def _start(argv, **kw):
    from quadlink.cli.procs import start
    return start(argv, **kw)


def _stop(p):
    from quadlink.cli.procs import stop
    if p is not None:
        stop(p, timeout_s=5.0)


def _free_port() -> int:
    from quadlink.cli.procs import free_udp_port
    return free_udp_port()


def slow_link(condition: str):
    """(telemetry Hz, one-way delay ms) of a slow-link condition: "slow" = (50, 20), "slow:HZ" = (HZ, 20),
    "slow:HZ+MS" = (HZ, MS); None for any other condition. ValueError for a malformed one (HZ in 1..1000, MS in
    0..1000 finite)."""
    if condition == "slow":
        return 50.0, 20.0
    if not condition.startswith("slow:"):
        return None
    hz_s, _, ms_s = condition[5:].partition("+")
    try:
        hz, ms = float(hz_s), float(ms_s) if ms_s else 20.0
    except ValueError:
        raise ValueError(f"condition {condition!r}: expected slow:HZ[+MS]") from None
    if not (1.0 <= hz <= 1000.0 and 0.0 <= ms <= 1000.0):
        raise ValueError(f"condition {condition!r}: telemetry must be 1..1000 Hz and the delay 0..1000 ms")
    return hz, ms


# fly waits 15 s (wall) for the vehicle's first HEARTBEAT by default; a RotorPy vehicle imports RotorPy and SciPy
# first (4.5 s at load 7, ~12 s seen at a heavier moment), so on a busy machine the default failed cases that would
# have flown. The wait only delays the failure of a vehicle that never comes up; a case's own value comes later and wins.
HEARTBEAT_WAIT = ("--heartbeat-timeout", "60")


def run_case(case: Case, out_dir: Path, timeout_s: float = 180.0) -> Outcome:
    """Fly one case; returns its Outcome (not yet judged)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ned, yaw = parse_step(case.step)
    cond = case.condition
    lockstep = is_lockstep(cond)
    port = _free_port()
    py = sys.executable
    vargv = [py, "-m", "sim_vehicle", "--autopilot", case.autopilot, "--quiet", *FAST_LAND[case.autopilot],
             *case.vehicle_args]
    h = start_height(case.step)
    if h > 0:
        # a step from altitude (e.g. a descent): climb to h, hold 1.5 s, then the step (the judged leg)
        wps = out_dir / "waypoints.csv"
        if yaw is None:
            wps.write_text("north_m,east_m,down_m,hold_s\n" f"0,0,{-h:g},1.5\n"
                           f"{ned[0]:g},{ned[1]:g},{ned[2] - h:g},2\n")
        else:
            wps.write_text("north_m,east_m,down_m,yaw_deg,hold_s\n" f"0,0,{-h:g},0,1.5\n"
                           f"{ned[0]:g},{ned[1]:g},{ned[2] - h:g},{yaw:g},2\n")
        where = ["--waypoints", str(wps)]
    else:
        where = ["--target", *(f"{v:g}" for v in ned), "--hold", "2"] + (["--yaw", f"{yaw:g}"] if yaw is not None
                                                                           else [])
    # lockstep: the vehicle's clock waits for us, so a frame slowed by a loaded machine is no danger; 3 s of wall
    # time instead of fly's 0.5 s default (a case's own --stale-s comes later and wins)
    stale = ["--stale-s", "3"] if lockstep else []
    # vfreeze:S@F: quadlink's controller frozen for S s of vehicle time at F x the offline settling (testkit/vfreeze.py)
    fly_cmd = ["-m", "quadlink", "fly"]
    if cond.startswith("vfreeze:"):
        # several freezes in one step: vfreeze:S@F+S2@F2 (testkit/vfreeze.py parse_all)
        spec = "+".join(f"{float(s):g}@{_freeze_delay_s(case, frac):.4f}"
                        for s, _, frac in (p.partition("@") for p in cond[8:].split("+")))
        fly_cmd = ["-m", "testkit.vfreeze", f"--legs={2 if h > 0 else 1}", spec, "fly"]
    fargv = [py, *fly_cmd, "--connect", f"udpin:127.0.0.1:{port}", "--frame", "ned", *where,
             "--output", case.output, "--out", str(out_dir), *stale, *HEARTBEAT_WAIT, *case.fly_args]
    for name, value in outputs.thrust_setup_params(case.output, autopilots.by_name(case.autopilot)):
        fargv += ["--param", f"{name}={value:g}"]             # what makes thrust mean thrust (ArduPilot)
    if lockstep:
        vargv.append("--lockstep")
    relay = None
    veh_port = port
    slow = slow_link(cond)
    if slow is not None:
        fargv += ["--telemetry-hz", f"{slow[0]:g}"]
        veh_port = _free_port()
        relay = _start([py, "-m", "testkit.impair", "--listen", f"127.0.0.1:{veh_port}", "--forward",
                        f"127.0.0.1:{port}", "--delay", f"{slow[1]:g}"])
    vargv += ["--out", f"udpout:127.0.0.1:{veh_port}"]
    stall = None
    if cond.startswith("stall:"):
        s, _, frac = cond[6:].partition("@")
        stall = (float(s), float(frac or 0.5))
    t0 = time.monotonic()
    err_path = out_dir / "fly.stderr"
    fly = veh = None
    try:
        with open(err_path, "wb") as ferr:
            fly = _start(fargv, stdout=subprocess.DEVNULL, stderr=ferr)
            time.sleep(0.3)
            sim_root = os.environ.get("MATRIX_SIM_ROOT")    # fly against another checkout's sim_vehicle
            veh = _start(vargv, env={"PYTHONPATH": sim_root}, cwd=sim_root) if sim_root else _start(vargv)
            if stall is not None:
                _stall_when_stepping(fly, err_path, case, stall, timeout_s)
            try:
                rc = fly.wait(timeout_s)
            except subprocess.TimeoutExpired:
                rc = None
    finally:
        _stop(fly)
        _stop(veh)
        _stop(relay)
    o = Outcome(case, rc, wall_s=time.monotonic() - t0)
    try:
        o.metrics = json.loads((out_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        o.metrics = {}
    o.log_tail = "\n".join(err_path.read_text(errors="replace").splitlines()[-8:]) if err_path.exists() else ""
    if cond == "nominal" and o.rc == 0:
        pts = _flown_path(out_dir)
        if pts is not None:
            _NOMINAL_PATHS[_path_key(case)] = pts
    if is_freeze(cond):
        pts = _flown_path(out_dir)
        if pts is not None:
            _, traj = offline(case.step)
            o.path_dev_offline_m = path_deviation(pts, traj - traj[0])
            ref = nominal_path(case, out_dir / "undisturbed", timeout_s)
            if ref is not None:
                o.path_dev_m = path_deviation(pts, ref)
    return o


_NOMINAL_PATHS: dict = {}


def _path_key(case: Case):
    return (case.autopilot, case.output, case.step, case.vehicle_args, case.fly_args)


def nominal_path(case: Case, out_dir: Path, timeout_s: float = 180.0):
    """The (n, 3) path (relative to the step start) the case flies without a freeze: its lockstep nominal
    flight (cached; flown here if the matrix did not fly it already)."""
    key = _path_key(case)
    if key not in _NOMINAL_PATHS:
        run_case(Case(case.autopilot, case.output, case.step, "nominal", case.vehicle_args, case.fly_args),
                 out_dir, timeout_s)
    return _NOMINAL_PATHS.get(key)


def _freeze_delay_s(case: Case, frac) -> float:
    """When a freeze starts [s after the step starts]: frac (default 0.5) x the offline settling of the step."""
    m, _ = offline(case.step)
    ts = [m[a]["settling_time_s"] for a in "xyz" if m[a].get("settling_time_s") and abs(m[a]["step"]) >= MOVING_M]
    return float(frac or 0.5) * (max(ts) if ts else 3.0)


def _stall_when_stepping(fly, err_path: Path, case: Case, stall, timeout_s: float) -> None:
    """SIGSTOP quadlink `frac` x the offline settling time after it logs the step start, for `dur` s."""
    dur, frac = stall
    delay = _freeze_delay_s(case, frac)
    deadline = time.monotonic() + timeout_s
    legs = 2 if start_height(case.step) > 0 else 1       # the judged step is the last leg
    while time.monotonic() < deadline and fly.poll() is None:
        if err_path.read_text(errors="replace").count("-> step") >= legs:
            break
        time.sleep(0.01)
    else:
        return
    time.sleep(delay)
    if fly.poll() is None:
        os.kill(fly.pid, signal.SIGSTOP)
        time.sleep(dur)
        os.kill(fly.pid, signal.SIGCONT)


def _flown_path(out_dir: Path):
    """The flown (telemetry) positions from the step start to the end of the hold, relative to the first."""
    try:
        z = np.load(out_dir / "internals.npz")
    except OSError:
        return None
    log, cols = z["log"], list(z["columns"])
    t_step = float(z["t_step_s"])
    if not math.isfinite(t_step) or log.shape[0] == 0:
        return None
    ph = log[:, cols.index("phase")]
    from quadlink.offboard.loop import PHASE_CODE
    starts = np.flatnonzero((ph[1:] == PHASE_CODE["step"]) & (ph[:-1] != PHASE_CODE["step"])) + 1
    if starts.size:                                      # the last leg (a step from altitude: the second)
        t_step = max(t_step, float(log[starts[-1], 0]))
    keep = (log[:, 0] >= t_step) & np.isin(ph, [PHASE_CODE["step"], PHASE_CODE["hold"]])
    rows = log[keep]
    if rows.shape[0] == 0:
        return None
    start = rows[0, [cols.index("x"), cols.index("y"), cols.index("z")]]
    return rows[:, [cols.index("x"), cols.index("y"), cols.index("z")]] - start


def tmpdir(prefix="matrix-") -> Path:
    return Path(tempfile.mkdtemp(prefix=prefix))


def run_all(cases, out_root: Path, jobs: int = 1, progress=None, **judge_kw) -> list:
    """Fly cases (lockstep ones `jobs` at a time; real-time ones one at a time, alone) and judge them (judge_kw:
    judge's criteria, e.g. max_settling_ratio, so a progress line says what the final table will)."""
    out_root = Path(out_root)
    results: list = [None] * len(cases)
    lock = threading.Lock()

    def work(i):
        c = cases[i]
        o = judge(run_case(c, out_root / c.name.replace("/", "_").replace(":", "-").replace("@", "at")), **judge_kw)
        with lock:
            results[i] = o
            if progress:
                progress(o)

    ls = [i for i, c in enumerate(cases) if is_lockstep(c.condition)]
    rt = [i for i, c in enumerate(cases) if not is_lockstep(c.condition)]
    threads: list = []
    for i in ls:
        while len([t for t in threads if t.is_alive()]) >= max(1, jobs):
            time.sleep(0.05)
        t = threading.Thread(target=work, args=(i,))
        t.start()
        threads.append(t)
    for t in threads:
        t.join()
    for i in rt:
        work(i)
    return results
