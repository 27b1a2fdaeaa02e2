"""One case of the flight matrix (issue 14 "What it must show"): a vehicle, an output, a step, a condition;
flown by two real processes (`sim_vehicle`, `quadlink fly`) over loopback UDP, judged against the offline
closed loop of the same step. Used by bench/matrix.py (the whole matrix, a table) and tests/test_fly_matrix.py
(a representative subset in CI).

Conditions
    nominal     lockstep vehicle (the vehicle's frame is the clock: fast, and judged in vehicle time)
    slow        real time, telemetry asked at 50 Hz, 20 ms added each way by testkit.impair
    stall:S@F   real time; quadlink is frozen (SIGSTOP) for S seconds starting F x the offline settling time
                after the step starts, then SIGCONT
Judgement (`judge`)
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadlink import autopilots, outputs

ROOT = Path(__file__).resolve().parents[1]
STEPS_NED = {"10,-10,-10": ((10.0, -10.0, -10.0), None), "3,-2,-4": ((3.0, -2.0, -4.0), None),
             "0,0,-5": ((0.0, 0.0, -5.0), None), "2,0,-2@90": ((2.0, 0.0, -2.0), 90.0)}
MOVING_M = 0.5
FAST_LAND = {"px4": ("--param", "MPC_LAND_SPEED=3", "--param", "COM_DISARM_LAND=0.5"),
             "ardupilot": ("--param", "LAND_SPEED=300")}


def start_height(text: str) -> float:
    """'STEP^H': the step starts H m above the take-off point (a descent when D > 0); 0 without ^."""
    _, _, h = text.partition("^")
    return float(h) if h else 0.0


def parse_step(text: str):
    """'N,E,D' or 'N,E,D@YAWDEG' (NED, yaw clockwise from North) -> ((n, e, d), yaw_deg | None); a '^H' suffix
    (the step starts H m up: fly climbs there first, then flies the step; see start_height) is ignored here."""
    text = text.partition("^")[0]
    if text in STEPS_NED:
        return STEPS_NED[text]
    pos, _, yaw = text.partition("@")
    v = tuple(float(a) for a in pos.split(","))
    if len(v) != 3:
        raise ValueError(f"step {text!r}: expected N,E,D[@YAW]")
    return v, (float(yaw) if yaw else None)


@dataclass
class Case:
    autopilot: str
    output: str
    step: str
    condition: str = "nominal"
    vehicle_args: tuple = ()
    fly_args: tuple = ()

    @property
    def name(self) -> str:
        return f"{self.autopilot}/{self.output}/{self.step}/{self.condition}"


@dataclass
class Outcome:
    case: Case
    rc: int | None
    metrics: dict = field(default_factory=dict)
    offline: dict = field(default_factory=dict)
    offline_own: dict = field(default_factory=dict)   # the same step offline with the gains the flight flew
    path_dev_m: float | None = None            # stalls: from the undisturbed flight's path
    path_dev_offline_m: float | None = None    # stalls: from the offline trajectory
    wall_s: float = 0.0
    failures: list = field(default_factory=list)
    log_tail: str = ""

    @property
    def ok(self) -> bool:
        return not self.failures


_OFFLINE_CACHE: dict = {}


def offline(step: str, gains=None):
    """(per-axis metrics, (n,3) paper-frame trajectory) of `quadlink simulate` for this step: its default gains
    (the paper's) or `gains`, sat switching (what `quadlink fly` flies attitude/rates with)."""
    from quadlink.analysis import metrics
    from quadlink.core.frames import flip_vec
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.sim.closedloop import simulate
    key = (step, None if gains is None else repr(gains))
    if key in _OFFLINE_CACHE:
        return _OFFLINE_CACHE[key]
    ned, yaw = parse_step(step)
    g = gains or load_gains()
    if g.function == "sign":
        g = g.replace(function="sat")        # what `quadlink fly` flies attitude/rates with (--switch auto)
    tgt = flip_vec(ned)
    res = simulate(load_airframe(), g, tgt, 20.0, yaw_rad=math.radians(-(yaw or 0.0)))
    m = metrics.sim_metrics(res)
    traj = np.column_stack([res.col("x"), res.col("y"), res.col("z")])
    _OFFLINE_CACHE[key] = (m, traj)
    return m, traj


def flown_gains(case: Case):
    """The Gains `quadlink fly` flew in this case: --gains NAME|FILE from its fly_args, else fly's default for
    the output (robust_inner for attitude/rates), --law applied, sat for a sign file (fly's --switch auto)."""
    from quadlink.cli.fly import DEFAULT_GAINS
    from quadlink.core.params import load_gains
    args = list(case.fly_args)
    name = args[args.index("--gains") + 1] if "--gains" in args[:-1] else DEFAULT_GAINS[case.output]
    g = load_gains(name)
    if "--law" in args[:-1]:
        g = g.replace(law=args[args.index("--law") + 1])
    return g.replace(function="sat") if g.function == "sign" else g


_OWN: dict = {}


def offline_own(case: Case):
    """offline() of the case's step with the gains the flight flew (flown_gains), cached per gains set."""
    g = flown_gains(case)
    key = (case.step, repr(g))
    if key not in _OWN:
        _OWN[key] = offline(case.step, g)
    return _OWN[key]


def path_deviation(points, path) -> float:
    """Max over points of the distance to the polyline `path` (both (n, 3))."""
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    worst = 0.0
    for chunk in np.array_split(points, max(1, len(points) // 256)):
        ap = chunk[:, None, :] - a[None, :, :]
        tt = np.clip(np.einsum("kij,ij->ki", ap, ab) / L2, 0.0, 1.0)
        d = ap - tt[..., None] * ab[None, :, :]
        dist = np.sqrt(np.einsum("kij,kij->ki", d, d)).min(axis=1)
        worst = max(worst, float(dist.max()))
    return worst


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


def run_case(case: Case, out_dir: Path, timeout_s: float = 180.0) -> Outcome:
    """Fly one case; returns its Outcome (not yet judged)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ned, yaw = parse_step(case.step)
    cond = case.condition
    lockstep = cond == "nominal"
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
    fargv = [py, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{port}", "--frame", "ned", *where,
             "--output", case.output, "--out", str(out_dir), *stale, *case.fly_args]
    for name, value in outputs.thrust_setup_params(case.output, autopilots.by_name(case.autopilot)):
        fargv += ["--param", f"{name}={value:g}"]             # what makes thrust mean thrust (ArduPilot)
    if lockstep:
        vargv.append("--lockstep")
    relay = None
    veh_port = port
    if cond == "slow":
        fargv += ["--telemetry-hz", "50"]
        veh_port = _free_port()
        relay = _start([py, "-m", "testkit.impair", "--listen", f"127.0.0.1:{veh_port}", "--forward",
                        f"127.0.0.1:{port}", "--delay", "20"])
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
    if lockstep and o.rc == 0:
        pts = _flown_path(out_dir)
        if pts is not None:
            _NOMINAL_PATHS[_path_key(case)] = pts
    if stall is not None:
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


def _stall_when_stepping(fly, err_path: Path, case: Case, stall, timeout_s: float) -> None:
    """SIGSTOP quadlink `frac` x the offline settling time after it logs the step start, for `dur` s."""
    dur, frac = stall
    m, _ = offline(case.step)
    ts = [m[a]["settling_time_s"] for a in "xyz" if m[a].get("settling_time_s") and abs(m[a]["step"]) >= MOVING_M]
    delay = frac * (max(ts) if ts else 3.0)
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


def judge(o: Outcome, *, max_overshoot_pct: float = 5.0, max_settling_ratio: float = 1.6,
          max_path_dev_m: float = 1.0) -> Outcome:
    """Fill o.failures (empty = pass), o.offline and o.offline_own.

    The settling yardstick is `quadlink simulate`'s own default (the paper's gains, sat): the issue's "1.6 x the
    offline quadlink simulate settling of the same step", one fixed reference for every gain set a flight may
    fly (a yardstick that moved with the flown gains would pass a slower gain set more easily). The ratio to the
    same step offline with the flown gains (robust_inner by default) is reported beside it (row(): *_ratio_own)."""
    m = o.metrics
    off, _ = offline(o.case.step)
    o.offline = {a: off[a] for a in "xyz"}
    try:
        own, _ = offline_own(o.case)
        o.offline_own = {a: own[a] for a in "xyz"}
    except (ValueError, OSError, KeyError):          # a gains file the offline loop cannot load: not reported
        o.offline_own = {}
    if o.rc != 0:
        o.failures.append(f"exit {o.rc}: {m.get('reason') if m else o.log_tail[-300:]}")
    if not m:
        o.failures.append("no metrics.json")
        return o
    if start_height(o.case.step) > 0:
        # a step from altitude is the flight's second leg: metrics.json's per-axis figures are of the whole
        # flight, its legs[] has the leg's overshoot (no per-axis settling)
        leg = (m.get("legs") or [{}])[-1]
        size = math.sqrt(sum(v * v for v in parse_step(o.case.step)[0]))
        os_m = leg.get("overshoot_m")
        if not o.case.condition.startswith("stall:") and (os_m is None or os_m > max_overshoot_pct / 100 * size):
            o.failures.append(f"leg overshoot {os_m} m > {max_overshoot_pct:g} % of {size:.2f} m")
    for a in "xyz" if start_height(o.case.step) == 0 else ():
        fa, oa = m.get(a) or {}, off[a]
        if abs(oa.get("step") or 0.0) < MOVING_M:
            continue
        if o.case.condition.startswith("stall:"):
            continue                        # a frozen controller: the path is what is judged (below)
        os_pct = fa.get("overshoot_pct")
        if os_pct is None or os_pct > max_overshoot_pct:
            o.failures.append(f"{a} overshoot {os_pct} % > {max_overshoot_pct:g} %")
        ts, to = fa.get("settling_time_s"), oa.get("settling_time_s")
        if ts is None or to is None or ts > max_settling_ratio * to:
            o.failures.append(f"{a} settling {ts} s > {max_settling_ratio:g} x offline {to} s")
    if o.case.condition.startswith("stall:"):
        if o.path_dev_m is None or o.path_dev_m > max_path_dev_m:
            o.failures.append(f"path deviation {o.path_dev_m} m > {max_path_dev_m:g} m")
    return o


def row(o: Outcome) -> dict:
    m = o.metrics or {}
    d = {"case": o.case.name, "ok": o.ok, "rc": o.rc, "wall_s": round(o.wall_s, 1)}
    for a in "xyz":
        fa, oa = m.get(a) or {}, o.offline.get(a) or {}
        if abs(oa.get("step") or 0.0) < MOVING_M:
            continue
        d[f"{a}_os"] = fa.get("overshoot_pct")
        ts, to = fa.get("settling_time_s"), oa.get("settling_time_s")
        d[f"{a}_ts"] = ts
        d[f"{a}_ratio"] = (ts / to) if ts and to else None
        too = (o.offline_own.get(a) or {}).get("settling_time_s")
        d[f"{a}_ratio_own"] = (ts / too) if ts and too else None
    d["flips"] = m.get("max_flips_per_s")
    d["path_dev_m"] = o.path_dev_m
    d["path_dev_offline_m"] = o.path_dev_offline_m
    d["failures"] = o.failures
    return d


def tmpdir(prefix="matrix-") -> Path:
    return Path(tempfile.mkdtemp(prefix=prefix))


def run_all(cases, out_root: Path, jobs: int = 1, progress=None) -> list:
    """Fly cases (lockstep ones `jobs` at a time; real-time ones one at a time, alone) and judge them."""
    out_root = Path(out_root)
    results: list = [None] * len(cases)
    lock = threading.Lock()

    def work(i):
        c = cases[i]
        o = judge(run_case(c, out_root / c.name.replace("/", "_").replace(":", "-").replace("@", "at")))
        with lock:
            results[i] = o
            if progress:
                progress(o)

    ls = [i for i, c in enumerate(cases) if c.condition == "nominal"]
    rt = [i for i, c in enumerate(cases) if c.condition != "nominal"]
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
