"""The full fuzz run: >= 100,000 hostile datagrams at each endpoint of sim_vehicle and of quadlink fly while
the vehicle flies to its target and holds there.

    python bench/fuzz_full.py [--count 100000] [--rate 4000] [--seed 1] [--json out/fuzz_full.json]

Over real UDP on 127.0.0.1: quadlink fly (udpin) <- sim_vehicle (real time, udpout) + a GCS-side monitor on
a second vehicle link. Once fly has asked for OFFBOARD, two `python -m testkit.fuzz` processes start:
  - at the vehicle's offboard-link socket: --role vehicle --takeover --spoof-controller (invalid setpoints,
    commands and parameter writes, half of them with the controller's own ids; valid setpoints from other
    senders; framing damage; commands/setpoints for other systems and components)
  - at quadlink's udpin port: --role controller (invalid telemetry from the vehicle's ids, wrong telemetry from
    other systems/components, framing damage)
The hold lasts until both are done. Pass: fly exits 0 having reached the target, the position error during
the hold stays below --max-hold-error, no handler error on either side, nothing crashed, and the bad packets
are counted (vehicle: parser rejections, rejected setpoints, ignored messages; fly: parser rejections,
refused telemetry). Prints the counters and writes them as JSON.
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

from quadlink.link import MavConnection  # noqa: E402
from quadlink.cli.procs import free_udp_port, start, stop  # noqa: E402

SUMMARY_RE = re.compile(r"rx (\d+) ok / (\d+) bad \(crc (\d+), signature (\d+)\), setpoints rejected (\d+), "
                        r"ignored (\d+), handler errors (\d+)")


def wait_log(path: Path, pattern: str, timeout_s: float, procs=()) -> re.Match:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        m = re.search(pattern, path.read_text(errors="replace"))
        if m:
            return m
        for p in procs:
            if p.poll() is not None:
                raise RuntimeError(f"a process exited ({p.args[:4]} -> {p.returncode}) before {pattern!r}")
        time.sleep(0.05)
    raise RuntimeError(f"no {pattern!r} in {path} within {timeout_s} s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=100_000, help="datagrams per endpoint (default 100000)")
    ap.add_argument("--rate", type=float, default=4000.0, help="datagrams per second per endpoint (default 4000)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--target", nargs=3, type=float, default=(2.0, -2.0, 3.0), metavar=("X", "Y", "Z"))
    ap.add_argument("--max-hold-error", type=float, default=0.15, help="m (default 0.15)")
    ap.add_argument("--max-rtt-ms", type=float, default=400.0,
                    help="fly's link guard (default 400 here: the flood itself raises the TIMESYNC round trip to "
                         "~160-180 ms, and the default 150 ms guard then lands the vehicle -- correctly, but this "
                         "run is about input handling)")
    ap.add_argument("--json", default="out/fuzz_full.json")
    ap.add_argument("--out-dir", default="out/fuzz_full")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fuzz_s = args.count / args.rate
    hold_s = fuzz_s + 15.0
    fly_port = free_udp_port()
    mon_port = free_udp_port()
    mon = MavConnection(f"udpin:127.0.0.1:{mon_port}", 255, 190)
    procs = {}
    start_ned = pos = None
    hold_err = []
    try:
        procs["fly"] = start([sys.executable, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{fly_port}",
                              "--frame", "paper", "--target", *map(str, args.target), "--hold", f"{hold_s:g}", "--no-land",
                              "--max-rtt-ms", f"{args.max_rtt_ms:g}",
                              "--out", str(out / "fly")], out / "fly.log")
        time.sleep(0.8)
        procs["vehicle"] = start([sys.executable, "-m", "sim_vehicle", "--out", f"udpout:127.0.0.1:{fly_port}",
                                  "--out", f"udpout:127.0.0.1:{mon_port}"], out / "vehicle.log")
        m = wait_log(out / "vehicle.log", r"links: udpout:\S+ \(local [\d.]+:(\d+)\)", 20, procs.values())
        veh_port = int(m.group(1))
        wait_log(out / "fly.log", r"arm -> offboard", 30, procs.values())
        common = ["--count", str(args.count), "--rate", f"{args.rate:g}"]
        t_fuzz = time.monotonic()
        procs["fuzz_vehicle"] = start([sys.executable, "-m", "testkit.fuzz", "--target", "udp",
                                       f"127.0.0.1:{veh_port}", "--seed", str(args.seed), "--role", "vehicle",
                                       "--controller", "245:191", "--takeover", "--spoof-controller", *common],
                                      out / "fuzz_vehicle.log")
        procs["fuzz_fly"] = start([sys.executable, "-m", "testkit.fuzz", "--target", "udp", f"127.0.0.1:{fly_port}",
                                   "--seed", str(args.seed + 1), "--role", "controller", *common],
                                  out / "fuzz_fly.log")
        print(f"fuzz_full: {args.count} datagrams at each endpoint (vehicle port {veh_port}, fly port {fly_port}) "
              f"at {args.rate:g}/s during a flight to {tuple(args.target)}; logs in {out}/", flush=True)
        in_hold = False
        while procs["fly"].poll() is None:
            for msg in mon.poll(0.05):
                if msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcComponent() == 1:
                    pos = (msg.x, msg.y, msg.z)
                    if start_ned is None:
                        start_ned = pos
            ftxt = (out / "fly.log").read_text(errors="replace")
            if not in_hold and "step -> hold" in ftxt:
                in_hold = True
            if in_hold and ("hold -> " in ftxt):
                in_hold = False                    # the hold ended (done, or an abort and its landing)
            if in_hold and pos is not None and start_ned is not None:
                tx, ty, tz = args.target
                tgt = (start_ned[0] + tx, start_ned[1] - ty, start_ned[2] - tz)
                hold_err.append(math.dist(pos, tgt))
            if time.monotonic() - t_fuzz > hold_s + 120:
                raise RuntimeError("the flight did not end")
        fuzz_rc = {k: procs[k].wait(120) for k in ("fuzz_vehicle", "fuzz_fly")}
        fly_rc = procs["fly"].returncode
    finally:
        for k in ("fuzz_vehicle", "fuzz_fly", "fly"):
            if k in procs:
                stop(procs[k], signal.SIGKILL if k != "fly" else signal.SIGINT)
        if "vehicle" in procs:
            stop(procs["vehicle"])
        mon.close()
    reps = {k: json.loads((out / f"{k}.log").read_text().split("fuzz: report ", 1)[1]) for k in ("fuzz_vehicle",
                                                                                               "fuzz_fly")}
    vtext = (out / "vehicle.log").read_text(errors="replace")
    ftext = (out / "fly.log").read_text(errors="replace")
    sm = SUMMARY_RE.search(vtext)
    veh = dict(zip(("rx_ok", "rx_bad", "crc", "signature", "setpoints_rejected", "ignored", "handler_errors"),
                   map(int, sm.groups()))) if sm else None
    link = json.loads((out / "fly" / "metrics.json").read_text()).get("link", {})
    res = {"count": args.count, "rate": args.rate, "seed": args.seed, "fly_exit": fly_rc, "fuzz_exit": fuzz_rc,
           "reached": "step -> hold" in ftext, "hold_samples": len(hold_err),
           "hold_max_err_m": round(max(hold_err), 4) if hold_err else None,
           "fuzz_vehicle": {k: reps["fuzz_vehicle"][k] for k in ("sent", "duration_s", "by_kind", "by_expect",
                                                                 "replies", "reply_types", "acks")},
           "fuzz_fly": {k: reps["fuzz_fly"][k] for k in ("sent", "duration_s", "by_kind", "by_expect", "replies")},
           "vehicle": veh, "fly_link": link,
           "tracebacks": vtext.count("Traceback") + ftext.count("Traceback")}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(res, indent=1))
    fv, ff = reps["fuzz_vehicle"], reps["fuzz_fly"]
    print(f"vehicle endpoint: {fv['sent']} sent in {fv['duration_s']:.1f} s ({fv['by_expect']}); vehicle counted "
          f"{veh}; it answered the fuzzer {fv['replies']} times, COMMAND_ACKs {fv['acks']}")
    print(f"fly endpoint:     {ff['sent']} sent in {ff['duration_s']:.1f} s ({ff['by_expect']}); fly counted "
          f"rx_bad {link.get('rx_bad')} (crc {link.get('rx_crc_errors')}, parse {link.get('rx_parse_errors')}, "
          f"truncated {link.get('rx_truncated')}, oversize {link.get('rx_oversize')}, unknown "
          f"{link.get('rx_unknown')}), telemetry refused {link.get('telemetry_rejected')}, handler errors "
          f"{link.get('handler_errors')}")
    print(f"flight: fly exit {fly_rc}, reached {res['reached']}, hold error max {res['hold_max_err_m']} m over "
          f"{len(hold_err)} samples; tracebacks {res['tracebacks']}")
    ok = (fly_rc == 0 and res["reached"] and all(v == 0 for v in fuzz_rc.values()) and veh is not None
          and veh["handler_errors"] == 0 and link.get("handler_errors", 0) == 0 and res["tracebacks"] == 0
          and res["hold_max_err_m"] is not None and res["hold_max_err_m"] <= args.max_hold_error
          and fv["sent"] == args.count and ff["sent"] == args.count
          and veh["rx_bad"] >= fv["by_expect"].get("parse", 0) and link.get("rx_bad", 0) >= ff["by_expect"].get(
              "parse", 0))
    print(f"verdict: {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
