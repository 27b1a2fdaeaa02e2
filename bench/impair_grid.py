"""Closed-loop flights of the paper's step through the impairment relay: loss x one-way delay grid.

    python bench/impair_grid.py [--loss 0,10,20,30,50] [--delay 0,20,50,100,150,200] [--jitter-frac 0]
                                [--output attitude] [--hold 5] [--max-rtt-ms MS] [--timeout 45] [--seed 1]
                                [--json out/impair_grid.json]

Per cell, over real UDP on 127.0.0.1: sim_vehicle (real time) sends to a testkit.impair.Relay with that
loss and delay in *both* directions, the relay forwards to `quadlink fly --target 10 10 10 --hold 2
--no-land`; a second, unimpaired vehicle link goes to a monitor in this script (LOCAL_POSITION_NED,
ATTITUDE, HEARTBEAT). Outcome of a cell:
  converged    fly reached the target within 0.1 m (exit 0) and the monitor saw the error inside --band
               (0.2 m = 2 % of the step) for the last 2 s of the hold; settling time = when the error last left the
               band, from the step start (monitor, 3-D)
  oscillating  reached, but the error during the last 2 s of the hold left the band (bounded: no divergence)
  failed safe  fly aborted (exit != 0, e.g. stale telemetry or its divergence guard) or was stopped after
               --timeout s without converging, and the vehicle stayed bounded (never more than 5 m farther
               from the target than it started, tilt < 60 deg) and ended in a hold/land mode or on the ground
  diverged     the vehicle left that envelope (or hit the ground faster than 2 m/s) while under control
The table is printed (markdown, for docs/reliability.md) and written as JSON.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import signal
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from testkit.impair import Relay  # noqa: E402
from quadlink.link import MavConnection  # noqa: E402
from quadlink.cli.procs import free_udp_port, start, stop  # noqa: E402

TARGET = (10.0, 10.0, 10.0)          # paper frame: x N, y W, z up
ENVELOPE_M = 5.0                     # beyond the start-to-target distance (17.3 m) = diverged
TILT_MAX_RAD = math.radians(60.0)


class Monitor:
    def __init__(self):
        self.port = free_udp_port()
        self.conn = MavConnection(f"udpin:127.0.0.1:{self.port}", 255, 190)
        self.start = None
        self.pos = None
        self.vz = 0.0
        self.tilt = 0.0
        self.max_err = 0.0
        self.max_tilt = 0.0
        self.custom_mode = None
        self.armed = False
        self.impact = 0.0
        self.diverged = None
        self.phase = "under quadlink"       # or "after quadlink" (the vehicle's own failsafe flies)
        self.trace = []                     # (wall s, err m) every ~0.1 s

    def target_ned(self):
        s = self.start
        return (s[0] + TARGET[0], s[1] - TARGET[1], s[2] - TARGET[2])

    def pump(self, t_s: float, watching: bool) -> None:
        t_end = time.monotonic() + t_s
        while time.monotonic() < t_end:
            for m in self.conn.poll(0.02):
                if m.get_srcComponent() != 1:
                    continue
                t = m.get_type()
                if t == "LOCAL_POSITION_NED":
                    self.pos, self.vz = (m.x, m.y, m.z), m.vz
                    if self.start is None:
                        self.start = self.pos
                    if watching:
                        err = math.dist(self.pos, self.target_ned())
                        self.max_err = max(self.max_err, err)
                        if not self.trace or time.monotonic() - self.trace[-1][0] >= 0.1:
                            self.trace.append((time.monotonic(), round(err, 3), self.phase))
                        if err > math.dist(self.start, self.target_ned()) + ENVELOPE_M and self.diverged is None:
                            self.diverged = f"{err:.1f} m from the target ({self.phase})"
                        if self.pos[2] >= self.start[2] - 0.05 and m.vz > 2.0:
                            self.impact = max(self.impact, m.vz)
                            if self.diverged is None:
                                self.diverged = f"hit the ground at {m.vz:.1f} m/s ({self.phase})"
                elif t == "ATTITUDE":
                    self.tilt = max(abs(m.roll), abs(m.pitch))
                    if watching:
                        self.max_tilt = max(self.max_tilt, self.tilt)
                        if self.tilt > TILT_MAX_RAD and self.diverged is None:
                            self.diverged = f"tilt {math.degrees(self.tilt):.0f} deg ({self.phase})"
                elif t == "HEARTBEAT":
                    self.custom_mode, self.armed = m.custom_mode, bool(m.base_mode & 128)

    def close(self):
        self.conn.close()


def run_cell(loss: float, delay: float, jitter: float, args, out: Path) -> dict:
    cell = out / f"loss{loss:g}_delay{delay:g}"
    cell.mkdir(parents=True, exist_ok=True)
    fly_port = free_udp_port()
    mon = Monitor()
    relay = Relay(("127.0.0.1", fly_port), loss_pct=loss, delay_ms=delay, jitter_ms=jitter, seed=args.seed).start()
    fly = veh = None
    res = {"loss_pct": loss, "delay_ms": delay, "jitter_ms": jitter}
    try:
        fly = start([sys.executable, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{fly_port}",
                     "--frame", "paper", "--target", *map(str, TARGET), "--hold", str(args.hold), "--no-land",
                     *(["--max-rtt-ms", f"{args.max_rtt_ms:g}"] if args.max_rtt_ms is not None else []),
                     "--output", args.output,
                     "--out", str(cell / "fly")], cell / "fly.log")
        time.sleep(0.8)
        veh = start([sys.executable, "-m", "sim_vehicle", "--out", f"udpout:127.0.0.1:{relay.listen_address[1]}",
                     "--out", f"udpout:127.0.0.1:{mon.port}"], cell / "vehicle.log")
        t0 = time.monotonic()
        watching = False
        stopped = False
        while fly.poll() is None:
            mon.pump(0.1, watching)
            ftxt = (cell / "fly.log").read_text(errors="replace")
            if not watching and "offboard -> step" in ftxt:
                watching = True
            if "hold -> done" in ftxt or "-> abort" in ftxt:
                mon.phase = "after quadlink"         # it stopped streaming (report writing may follow)
            if time.monotonic() - t0 > args.timeout:
                stop(fly, signal.SIGINT, 60)           # Ctrl-C: fly lands (or the vehicle's failsafe does)
                stopped = True
                break
        rc = fly.wait(60)
        # what does the vehicle do afterwards? (fly gone: offboard-loss failsafe, or fly's land request)
        mon.phase = "after quadlink"
        mon.pump(3.0, watching)
        (cell / "trace.json").write_text(json.dumps(mon.trace))
        text = (cell / "fly.log").read_text(errors="replace")
        res["fly_exit"] = rc
        res["reached"] = "step -> hold" in text
        m = re.search(r"ABORT: (.*)", text) or re.search(r"FAILED: (.*)", text)
        res["abort"] = m.group(1).strip() if m else ("stopped after timeout" if stopped else None)
        m = re.search(r"within [\d.]+ m after ([\d.]+) s", text)
        res["reached_s"] = float(m.group(1)) if m else None
        res["max_err_after_m"] = max((e for _t, e, ph in mon.trace if ph == "after quadlink"), default=None)
        if "Traceback" in text or "Error:" in text:
            res["outcome"], res["why"] = "error", text.strip().splitlines()[-1][:120]
            return res
        res["max_err_m"] = round(mon.max_err, 2)
        res["max_tilt_deg"] = round(math.degrees(mon.max_tilt), 1)
        res["final_mode"] = mon.custom_mode
        res["relay"] = relay.stats()
        settle = None
        try:
            mj = json.loads((cell / "fly" / "metrics.json").read_text())
            ts = [mj[a].get("settling_time_s") for a in "xyz"]
            settle = max(ts) if all(t is not None for t in ts) else None
        except (OSError, ValueError, KeyError, TypeError):
            pass
        res["settling_s"] = None if settle is None else round(settle, 2)
        # after a normal --no-land completion the vehicle's own offboard-loss failsafe flies (the last setpoint
        # is held for COM_OF_LOSS_T, then AUTO.LOITER): reported (max_err_after_m), not counted as divergence
        normal_end = rc == 0 and res["reached"]
        # settling from the monitor (3-D error, unimpaired link): last time the error left the band while
        # quadlink was flying, relative to the step start; the last 2 s of the hold must be inside the band
        under = [(t, e) for t, e, ph in mon.trace if ph == "under quadlink"]
        res["hold_err_m"] = None
        if under:
            t_end = under[-1][0]
            last = [e for t, e in under if t >= t_end - 2.0]
            res["hold_err_m"] = round(max(last), 3)
            out_of_band = [t for t, e in under if e > args.band]
            res["settle_monitor_s"] = round((out_of_band[-1] if out_of_band else under[0][0]) - under[0][0], 2)
        if mon.diverged and not (normal_end and "after quadlink" in mon.diverged):
            res["outcome"], res["why"] = "diverged", mon.diverged
        elif normal_end and res["hold_err_m"] is not None and res["hold_err_m"] <= args.band:
            res["outcome"], res["why"] = "converged", ""
        elif normal_end:
            res["outcome"], res["why"] = "oscillating", f"hold error up to {res['hold_err_m']} m (bounded)"
        else:
            res["outcome"], res["why"] = "failed safe", res["abort"] or f"exit {rc}"
        res["wall_s"] = round(time.monotonic() - t0, 1)
    finally:
        if fly is not None and fly.poll() is None:
            stop(fly, signal.SIGKILL)
        if veh is not None:
            stop(veh)
        relay.stop()
        mon.close()
    return res


def _terminate(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    signal.signal(signal.SIGTERM, _terminate)     # so the children are stopped (finally blocks) on SIGTERM
    signal.signal(signal.SIGINT, signal.default_int_handler)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--loss", default="0,10,20,30,50", help="loss percentages (comma list)")
    ap.add_argument("--delay", default="0,20,50,75,100,150,200", help="one-way delays in ms (comma list)")
    ap.add_argument("--jitter-frac", type=float, default=0.0, help="jitter as a fraction of the delay")
    ap.add_argument("--output", choices=("attitude", "rates", "actuator"), default="attitude")
    ap.add_argument("--timeout", type=float, default=45.0, help="wall seconds per flight before Ctrl-C")
    ap.add_argument("--hold", type=float, default=5.0, help="hold at the target [s] (default 5)")
    ap.add_argument("--max-rtt-ms", type=float, default=None, help="pass --max-rtt-ms to quadlink fly")
    ap.add_argument("--band", type=float, default=0.2, help="settling band [m] (2 %% of the 10 m step)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default="out/impair_grid.json")
    ap.add_argument("--out-dir", default="out/impair_grid")
    args = ap.parse_args(argv)
    losses = [float(x) for x in args.loss.split(",")]
    delays = [float(x) for x in args.delay.split(",")]
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for loss in losses:
        for delay in delays:
            r = run_cell(loss, delay, delay * args.jitter_frac, args, out)
            rows.append(r)
            print(f"loss {loss:4g} %  delay {delay:5g} ms: {r['outcome']:11s} reached {r.get('reached_s')} s, "
                  f"settling {r.get('settle_monitor_s')} s (fly metrics {r.get('settling_s')}), hold err "
                  f"{r.get('hold_err_m')} m, "
                  f"max err {r.get('max_err_m')} m (after quadlink {r.get('max_err_after_m')}), max tilt {r.get('max_tilt_deg')} deg"
                  f"{'  (' + r['why'] + ')' if r['why'] else ''}", flush=True)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({"args": vars(args), "cells": rows}, indent=1))
    # markdown table: rows = loss, columns = delay
    print()
    print("| loss \\ one-way delay | " + " | ".join(f"{d:g} ms" for d in delays) + " |")
    print("|---|" + "---|" * len(delays))
    for loss in losses:
        cells = []
        for delay in delays:
            r = next(c for c in rows if c["loss_pct"] == loss and c["delay_ms"] == delay)
            if r["outcome"] == "converged":
                cells.append(f"converged, settles {r['settle_monitor_s']} s")
            elif r["outcome"] == "oscillating":
                cells.append(f"oscillating ±{r['hold_err_m']} m")
            elif r["outcome"] == "error":
                cells.append(f"error ({r['why'][:40]})")
            elif r["outcome"] == "failed safe":
                cells.append(f"failed safe ({r['why'][:40]})")
            else:
                cells.append(f"**diverged** ({r['why']})")
        print(f"| {loss:g} % | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
