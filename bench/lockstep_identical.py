"""Same flights before and after a speed change: fly lockstep flights from two source trees and compare them bit
for bit (issue 12 item 1: a lockstep speed-up must not change what flies).

Per flight (a `quadlink fly` against `sim-vehicle --lockstep`, both started with the tree as working directory,
so `python -m` imports that tree's quadlink and sim_vehicle):
  - the vehicle's state log (--log: t_us, mode, armed, 12 states, 4 rotor speeds per control period) up to the
    last tick of quadlink's log,
  - quadlink's internals.npz (every logged column except latency_us, a wall-clock figure),
  - the vehicle's .tlog: the packets it sent (vehicle time > 0, up to the same time; TIMESYNC excluded: it
    carries wall time) and the setpoints it received, byte for byte and in order, except the sequence number and
    CRC (both count every packet sent, the wall-clock resends and heartbeats included).
Known wall-time dependence, reported but not counted as a difference: SYS_STATUS.errors_count2 (the vehicle's
count of ignored messages: setpoints streamed before the mode switch are ignored, and how many arrive before it
depends on wall time; two runs of one tree differ there too), and a start-up race in which EXTENDED_SYS_STATE's
first frame is stamped 4 ms instead of 0 (the first answered frame vs the wall-clock resend before it).

    .venv/bin/python bench/lockstep_identical.py record TREE OUT_DIR [--flights px4:actuator,...]
    .venv/bin/python bench/lockstep_identical.py compare OUT_A OUT_B
    .venv/bin/python bench/lockstep_identical.py both TREE_A TREE_B WORK_DIR      # record both, compare
Exit status 0: every flight identical (up to the known cases above); 1: a difference (printed).
"""
from __future__ import annotations

import argparse
import collections
import os
import pickle
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

FLIGHTS = ("px4:actuator", "px4:attitude", "ardupilot:attitude", "px4:rates", "ardupilot:rates")
FAST_LAND = {"px4": ("--param", "MPC_LAND_SPEED=3", "--param", "COM_DISARM_LAND=0.5"),
             "ardupilot": ("--param", "LAND_SPEED=300")}
TIMESYNC, SYS_STATUS, EXT_SYS_STATE = 111, 1, 245
SETPOINT_IDS = (82, 84, 139)        # SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED, SET_ACTUATOR_CONTROL_TARGET
LATENCY_COL = "latency_us"


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _tlog_packets(path: Path) -> list:
    """[(t_us, packet bytes)] of a .tlog."""
    b = path.read_bytes()
    out, i = [], 0
    while i + 8 < len(b):
        ts = struct.unpack(">Q", b[i:i + 8])[0]
        i += 8
        n = (12 + b[i + 1] + (13 if b[i + 2] & 1 else 0)) if b[i] == 0xFD else (8 + b[i + 1])
        out.append((ts, b[i:i + n]))
        i += n
    return out


def _msg_id(p: bytes) -> int:
    return p[7] | (p[8] << 8) | (p[9] << 16) if p[0] == 0xFD else p[5]


def fly_one(tree: Path, out: Path, autopilot: str, output: str, timeout_s: float = 180.0) -> dict:
    import numpy as np
    out.mkdir(parents=True, exist_ok=True)
    port = _free_udp_port()
    tlog, csv_log, fly_dir = out / "vehicle.tlog", out / "vehicle.csv", out / "fly"
    py = sys.executable
    fargv = [py, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{port}", "--frame", "paper",
             "--target", "2", "1", "3", "--output", output, "--hold", "1", "--out", str(fly_dir), "--no-plots"]
    if autopilot == "ardupilot":
        fargv += ["--param", "GUID_OPTIONS=8"]
    vargv = [py, "-m", "sim_vehicle", "--autopilot", autopilot, "--quiet", "--out", f"udpout:127.0.0.1:{port}",
             "--lockstep", "--log", str(csv_log), "--tlog", str(tlog), *FAST_LAND[autopilot]]
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    kw = dict(cwd=str(tree), env=env, stdin=subprocess.DEVNULL, start_new_session=True)
    fly = subprocess.Popen(fargv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)
    time.sleep(0.3)                           # the controller binds its udpin port before the vehicle sends
    veh = subprocess.Popen(vargv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)
    try:
        _, err = fly.communicate(timeout=timeout_s)
        rc = fly.returncode
    finally:
        for p in (fly, veh):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
    from quadlink.offboard.loop import LOG_COLUMNS
    internals = np.load(fly_dir / "internals.npz")["log"]
    t_end_us = round(float(internals[-1, 0]) * 1e6)
    rows = [ln for ln in csv_log.read_text().splitlines()[1:] if int(ln.split(",", 1)[0]) <= t_end_us]
    cols = [i for i, c in enumerate(LOG_COLUMNS) if c != LATENCY_COL]
    pk = [(t, p) for t, p in _tlog_packets(tlog) if t <= t_end_us]
    return {"rc": rc, "err": err.decode(errors="replace")[-800:] if rc else "", "rows": rows,
            "internals": internals[:, cols], "packets": pk}


def record(tree: Path, out: Path, flights) -> dict:
    res = {}
    for spec in flights:
        ap, output = spec.split(":")
        r = fly_one(tree, out / f"{ap}_{output}", ap, output)
        res[spec] = r
        print(f"  {tree} {spec}: exit {r['rc']}, {len(r['rows'])} state rows, {r['internals'].shape[0]} ticks, "
              f"{len(r['packets'])} packets" + (f"\n{r['err']}" if r["rc"] else ""), flush=True)
    with open(out / "flights.pkl", "wb") as f:
        pickle.dump(res, f)
    return res


def _norm(p: bytes) -> bytes:
    """A packet without its sequence number and CRC (both count every packet sent, including the wall-clock
    resends before the first answer and quadlink's wall-clock heartbeats) and, in SYS_STATUS, without
    errors_count2 (the vehicle's count of ignored messages: wall-time dependent, see the module docstring)."""
    if p[0] != 0xFD:
        return bytes(p[1:2]) + bytes(p[3:-2])
    if _msg_id(p) == SYS_STATUS:
        pl = bytearray(p[10:-2]) + bytes(43)
        pl[24:26] = b"\0\0"                     # errors_count2 (uint16 at wire offset 24)
        return bytes(p[2:4]) + bytes(p[5:10]) + bytes(pl)
    return bytes(p[1:4]) + bytes(p[5:-2])


def _norm_exact(p: bytes) -> bytes:
    return bytes(p[1:4]) + bytes(p[5:-2]) if p[0] == 0xFD else bytes(p[1:2]) + bytes(p[3:-2])


def compare(a: dict, b: dict) -> bool:
    import numpy as np
    ok = True
    for k in a:
        if k not in b:
            print(f"{k}: only in the first recording")
            ok = False
            continue
        ra, rb = a[k], b[k]
        ia, ib = ra["internals"], rb["internals"]
        same_int = ia.shape == ib.shape and np.array_equal(ia, ib, equal_nan=True)
        va = [(t, p) for t, p in ra["packets"] if p[5] == 1 and t > 0 and _msg_id(p) != TIMESYNC]
        vb = [(t, p) for t, p in rb["packets"] if p[5] == 1 and t > 0 and _msg_id(p) != TIMESYNC]
        sa = [(t, _norm_exact(p)) for t, p in ra["packets"] if p[5] != 1 and _msg_id(p) in SETPOINT_IDS]
        sb = [(t, _norm_exact(p)) for t, p in rb["packets"] if p[5] != 1 and _msg_id(p) in SETPOINT_IDS]
        exact = [(t, _norm_exact(p)) for t, p in va] == [(t, _norm_exact(p)) for t, p in vb]
        known = exact or [(t, _norm(p)) for t, p in va] == [(t, _norm(p)) for t, p in vb]
        note = ""
        if not known:
            # the start-up race: EXTENDED_SYS_STATE's first frame at 4 ms instead of 0 (t > 0 filter) -- compare
            # without the first 10 ms of EXTENDED_SYS_STATE
            def early(v):
                return [(t, _norm(p)) for t, p in v if not (_msg_id(p) == EXT_SYS_STATE and t <= 10_000)]
            if early(va) == early(vb):
                known, note = True, " (start-up race: EXTENDED_SYS_STATE's first frame)"
        if exact:
            vtxt = "identical"
        elif known:
            vtxt = "identical up to known wall-time fields" + (note or " (SYS_STATUS.errors_count2)")
        else:
            ca = collections.Counter(_msg_id(p) for _, p in va)
            cb = collections.Counter(_msg_id(p) for _, p in vb)
            cnt = {m: (ca[m], cb[m]) for m in set(ca) | set(cb) if ca[m] != cb[m]}
            first = next((i for i, (x, y) in enumerate(zip(va, vb)) if x != y), min(len(va), len(vb)))
            vtxt = (f"DIFFER (counts per id {cnt}; first difference at packet {first}: "
                    f"{va[first] if first < len(va) else None} vs {vb[first] if first < len(vb) else None})")
        same = ra["rc"] == rb["rc"] and ra["rows"] == rb["rows"] and same_int and known and sa == sb
        ok = ok and same
        print(f"{k}: {'SAME' if same else 'DIFFERENT'} | exit {ra['rc']} / {rb['rc']} | state rows "
              f"{'equal' if ra['rows'] == rb['rows'] else 'DIFFER'} ({len(ra['rows'])} / {len(rb['rows'])}) | "
              f"internals {'equal' if same_int else 'DIFFER'} {ia.shape} / {ib.shape} | setpoints "
              f"{'equal' if sa == sb else 'DIFFER'} ({len(sa)} / {len(sb)}) | vehicle packets {vtxt} "
              f"({len(va)} / {len(vb)})")
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("tree", type=Path)
    r.add_argument("out", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    b = sub.add_parser("both")
    b.add_argument("tree_a", type=Path)
    b.add_argument("tree_b", type=Path)
    b.add_argument("work", type=Path)
    for p in (r, b):
        p.add_argument("--flights", default=",".join(FLIGHTS), help="autopilot:output,... (default %(default)s)")
    args = ap.parse_args(argv)
    print(f"lockstep_identical: load average {os.getloadavg()[0]:.2f}", flush=True)
    if args.cmd == "record":
        record(args.tree.resolve(), args.out, args.flights.split(","))
        return 0
    if args.cmd == "compare":
        with open(args.a / "flights.pkl", "rb") as fa, open(args.b / "flights.pkl", "rb") as fb:
            return 0 if compare(pickle.load(fa), pickle.load(fb)) else 1
    flights = args.flights.split(",")
    ra = record(args.tree_a.resolve(), args.work / "a", flights)
    rb = record(args.tree_b.resolve(), args.work / "b", flights)
    return 0 if compare(ra, rb) else 1


if __name__ == "__main__":
    sys.exit(main())
