"""Soak: a long real-time hover of the bundled vehicle flown by `quadlink fly`; memory flat, error bounded?

    python bench/soak.py [--minutes 30] [--height 3] [--every 10] [--autopilot px4] [--output attitude]
                         [--json out/soak.json] [--out-dir out/soak]

Three processes over real UDP on 127.0.0.1:
  sim_vehicle (real time)  --out udpout:<fly port>  --out udpout:<monitor port>
  quadlink fly             --connect udpin:<fly port> --target 0 0 H --hold <minutes*60> (then lands)
  this script              a ground-station-style listener on <monitor port> (LOCAL_POSITION_NED)
Every --every seconds of the hold it records: the RSS (VmRSS) and CPU share of both processes, the
position error |p - target| of the last sample and the largest one in the window. At the end it prints the
table and a verdict: the RSS slope of each process (least squares over the second half of the hold, KiB/min,
and growth over the whole hold), and the largest position error. Exit code 0 if memory is flat (slope below
--max-slope-kib-min, default 32, on each process) and the error bounded (below --max-error, default 0.1 m).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink import autopilots, outputs  # noqa: E402
from quadlink.link import MavConnection  # noqa: E402
from quadlink.cli.procs import free_udp_port, start, stop  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")


def rss_kib(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def cpu_s(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK       # utime + stime
    except (OSError, IndexError, ValueError):
        return None


def slope_per_min(ts, ys) -> float:
    """Least-squares slope of ys over ts (s), per minute."""
    n = len(ts)
    if n < 2:
        return 0.0
    mt, my = sum(ts) / n, sum(ys) / n
    den = sum((t - mt) ** 2 for t in ts)
    return 60.0 * sum((t - mt) * (y - my) for t, y in zip(ts, ys)) / den if den > 0 else 0.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="hold duration (default 30)")
    ap.add_argument("--height", type=float, default=3.0, help="hover height above the start [m] (default 3)")
    ap.add_argument("--every", type=float, default=10.0, help="sampling period [s] (default 10)")
    ap.add_argument("--settle", type=float, default=5.0,
                    help="seconds after arriving within 0.1 m before the first window starts (default 5)")
    ap.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    ap.add_argument("--output", choices=("attitude", "rates", "actuator"), default="attitude")
    ap.add_argument("--rate-hz", type=float, default=250.0)
    ap.add_argument("--max-slope-kib-min", type=float, default=32.0)
    ap.add_argument("--max-error", type=float, default=0.1)
    ap.add_argument("--json", default=None, help="write the samples and verdict here")
    ap.add_argument("--out-dir", default="out/soak", help="process logs (default out/soak)")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    hold_s = args.minutes * 60.0
    fly_port, mon_port = free_udp_port(), free_udp_port()
    mon = MavConnection(f"udpin:127.0.0.1:{mon_port}", 255, 190)
    veh = fly = None
    rows = []
    try:
        fly_argv = [sys.executable, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{fly_port}",
                    "--frame", "paper", "--target", "0", "0", f"{args.height:g}", "--hold", f"{hold_s:g}", "--output", args.output,
                    "--autopilot", args.autopilot, "--rate-hz", f"{args.rate_hz:g}"]
        for name, value in outputs.thrust_setup_params(args.output, autopilots.by_name(args.autopilot)):
            fly_argv += ["--param", f"{name}={value:g}"]        # what makes thrust mean thrust (ArduPilot)
        fly = start(fly_argv, out / "fly.log")
        time.sleep(1.0)              # fly binds its udpin port before the vehicle sends to it
        veh = start([sys.executable, "-m", "sim_vehicle", "--autopilot", args.autopilot,
                     "--rate-hz", f"{args.rate_hz:g}",
                     "--out", f"udpout:127.0.0.1:{fly_port}", "--out", f"udpout:127.0.0.1:{mon_port}"],
                    out / "vehicle.log")
        print(f"soak: vehicle pid {veh.pid}, fly pid {fly.pid}; hover {args.height:g} m for {args.minutes:g} min; "
              f"logs in {out}/", flush=True)
        start_ned = None
        pos = None
        t_arrive = None
        t_deadline = time.monotonic() + 120.0
        # wait for the start position, then for arrival within 0.1 m of the target
        while True:
            if fly.poll() is not None or veh.poll() is not None:
                raise RuntimeError(f"a process ended early (fly {fly.returncode}, vehicle {veh.returncode}); "
                                   f"see {out}/")
            if time.monotonic() > t_deadline:
                raise RuntimeError("no arrival at the hover point within 120 s")
            for m in mon.poll(0.05):
                if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcComponent() == 1:
                    pos = (m.x, m.y, m.z)
                    if start_ned is None:
                        start_ned = pos
            if start_ned is not None and pos is not None:
                tgt = (start_ned[0], start_ned[1], start_ned[2] - args.height)
                if math.dist(pos, tgt) < 0.1:
                    t_arrive = time.monotonic()
                    break
        print(f"soak: at the hover point {time.monotonic() - (t_deadline - 120.0):.1f} s after start", flush=True)
        hdr = f"{'t [s]':>8} {'veh RSS KiB':>12} {'fly RSS KiB':>12} {'veh CPU %':>9} {'fly CPU %':>9} " \
              f"{'err [m]':>9} {'max err [m]':>11}"
        print(hdr, flush=True)
        t_arrive += args.settle
        while time.monotonic() < t_arrive:
            mon.poll(0.05)
        next_t = t_arrive + args.every
        win_max = 0.0
        last_cpu = (cpu_s(veh.pid), cpu_s(fly.pid), time.monotonic())
        while time.monotonic() - t_arrive < hold_s - args.settle - 1.0:
            if fly.poll() is not None or veh.poll() is not None:
                raise RuntimeError(f"a process ended during the hold (fly {fly.returncode}, vehicle "
                                   f"{veh.returncode}); see {out}/")
            for m in mon.poll(0.05):
                if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcComponent() == 1:
                    pos = (m.x, m.y, m.z)
                    win_max = max(win_max, math.dist(pos, tgt))
            now = time.monotonic()
            if now >= next_t:
                c = (cpu_s(veh.pid), cpu_s(fly.pid), now)
                dt = c[2] - last_cpu[2]
                row = {"t_s": round(now - t_arrive, 1), "veh_rss_kib": rss_kib(veh.pid),
                       "fly_rss_kib": rss_kib(fly.pid),
                       "veh_cpu_pct": round(100 * (c[0] - last_cpu[0]) / dt, 1),
                       "fly_cpu_pct": round(100 * (c[1] - last_cpu[1]) / dt, 1),
                       "err_m": math.dist(pos, tgt), "max_err_m": win_max}
                last_cpu = c
                rows.append(row)
                print(f"{row['t_s']:8.1f} {row['veh_rss_kib']:12d} {row['fly_rss_kib']:12d} "
                      f"{row['veh_cpu_pct']:9.1f} {row['fly_cpu_pct']:9.1f} {row['err_m']:9.4f} "
                      f"{row['max_err_m']:11.4f}", flush=True)
                win_max = 0.0
                next_t += args.every
        # the fly process now lands and exits by itself
        try:
            fly_rc = fly.wait(180)
        except subprocess.TimeoutExpired:
            fly_rc = stop(fly, signal.SIGINT, 60)
    finally:
        if fly is not None and fly.poll() is None:
            stop(fly, signal.SIGINT, 30)
        if veh is not None:
            stop(veh)
        mon.close()
    fly_rc = fly.returncode
    half = [r for r in rows if r["t_s"] >= rows[-1]["t_s"] / 2] if rows else []
    verdict = {"rows": len(rows), "hold_s": hold_s, "fly_exit": fly_rc}
    for who in ("veh", "fly"):
        key = f"{who}_rss_kib"
        verdict[f"{who}_rss_first_kib"] = rows[0][key] if rows else None
        verdict[f"{who}_rss_last_kib"] = rows[-1][key] if rows else None
        verdict[f"{who}_rss_max_kib"] = max(r[key] for r in rows) if rows else None
        verdict[f"{who}_slope_all_kib_min"] = round(slope_per_min([r["t_s"] for r in rows],
                                                                  [r[key] for r in rows]), 2)
        verdict[f"{who}_slope_2nd_half_kib_min"] = round(slope_per_min([r["t_s"] for r in half],
                                                                       [r[key] for r in half]), 2)
        verdict[f"{who}_cpu_mean_pct"] = round(sum(r[f"{who}_cpu_pct"] for r in rows) / max(1, len(rows)), 1)
    verdict["max_err_m"] = max((r["max_err_m"] for r in rows), default=None)
    flat = all(abs(verdict[f"{w}_slope_2nd_half_kib_min"]) <= args.max_slope_kib_min for w in ("veh", "fly"))
    bounded = verdict["max_err_m"] is not None and verdict["max_err_m"] <= args.max_error
    verdict["memory_flat"], verdict["error_bounded"] = flat, bounded
    print()
    for who, name in (("veh", "sim_vehicle"), ("fly", "quadlink fly")):
        print(f"{name:13s}: RSS {verdict[f'{who}_rss_first_kib']} -> {verdict[f'{who}_rss_last_kib']} KiB "
              f"(max {verdict[f'{who}_rss_max_kib']}), slope {verdict[f'{who}_slope_all_kib_min']:+.2f} KiB/min "
              f"overall, {verdict[f'{who}_slope_2nd_half_kib_min']:+.2f} KiB/min over the 2nd half; "
              f"CPU {verdict[f'{who}_cpu_mean_pct']:.1f} % of a core")
    print(f"position error during the hold: max {verdict['max_err_m']:.4f} m (limit {args.max_error:g})")
    print(f"quadlink fly exit code {fly_rc} (0 = landed and disarmed)")
    print(f"verdict: memory {'FLAT' if flat else 'GROWING'}, error {'BOUNDED' if bounded else 'TOO LARGE'}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"args": vars(args), "samples": rows, "verdict": verdict}, indent=1))
    return 0 if flat and bounded and fly_rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
