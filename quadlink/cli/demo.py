"""`quadlink demo`: start the bundled vehicle on free loopback ports, fly the paper's [10, 10, 10] step over
real UDP with `quadlink fly`, land, and print Table I three ways: the paper, offline `simulate`, flown.

    quadlink demo [--out DIR] [--realtime] [--output attitude|rates|actuator] [--autopilot px4|ardupilot]

Lockstep (default): the vehicle advances its clock only as the controller answers (docs/sim_vehicle.md), so
the 20 s flight takes a few seconds of wall time and is deterministic; `--realtime` runs both at wall speed.
The step is the paper's: [10, 10, 10] in the paper frame (x North, y West, z Up) = NED (10, -10, -10).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import time

from quadlink import autopilots, outputs
from quadlink.offboard.offboard import OUTPUTS
from quadlink.cli import procs

PAPER_STEP = (10.0, 10.0, 10.0)
RECORD_S = 20.0          # the paper's Fig. 3/4 horizon, and `quadlink simulate`'s default duration


def add_parser(subparsers) -> None:
    import argparse
    p = subparsers.add_parser("demo", help="fly the paper's step against the bundled vehicle over UDP",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/demo", metavar="DIR", help="report directory (default out/demo)")
    p.add_argument("--realtime", action="store_true", help="real time instead of lockstep")
    p.add_argument("--output", choices=OUTPUTS, default="actuator",
                   help="setpoint type (default actuator: the paper's full U1..U4, comparable to simulate)")
    p.add_argument("--autopilot", choices=autopilots.names(), default="px4", help="vehicle personality")
    p.add_argument("--rate-hz", type=float, default=250.0, metavar="HZ", help="controller and telemetry rate")
    p.add_argument("--quiet", action="store_true", help="no per-transition log lines")
    p.set_defaults(run=run)


DEMO_MIN_RATE_HZ = 100.0      # 100 and 1000 Hz measured to fly the step (flown vs offline: Table I three ways)


def vehicle_argv(autopilot: str, controller_port: int, *, lockstep: bool, rate_hz: float = 250.0,
                 extra=()) -> list:
    """sim-vehicle command line: send to our udpin port; lockstep unless real time (docs/sim_vehicle.md)."""
    argv = [sys.executable, "-m", "sim_vehicle", "--autopilot", autopilot,
            "--out", f"udpout:127.0.0.1:{controller_port}", "--rate-hz", f"{rate_hz:g}"]
    if lockstep:
        argv.append("--lockstep")
    argv.extend(extra)
    return argv


def start_vehicle(argv, log_path=None) -> subprocess.Popen:
    return procs.start(argv, log_path)


def stop_vehicle(p: subprocess.Popen) -> None:
    procs.stop(p, timeout_s=5.0)


def offline_metrics(airframe, gains, rate_hz: float) -> dict:
    from quadlink.analysis import metrics
    from quadlink.sim.closedloop import simulate
    res = simulate(airframe, gains, PAPER_STEP, RECORD_S, rate_hz=rate_hz)
    return metrics.sim_metrics(res)


def run(args) -> int:
    from quadlink.analysis import metrics
    from quadlink.offboard.flight import Flight, FlyConfig
    from quadlink.offboard.report import write_report
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.cli.main import CliError, output_dir
    if not (math.isfinite(args.rate_hz) and DEMO_MIN_RATE_HZ <= args.rate_hz <= 1000.0):
        # 1e308 crashed (OverflowError traceback); 1 and 20 Hz flew until the paper's SMC produced a non-finite
        # actuator setpoint (the discrete-time laws need the rate), 2 Hz diverged (tilt 64 deg): exit 1 each
        raise CliError(f"--rate-hz must be in {DEMO_MIN_RATE_HZ:g}..1000 Hz (the paper's SMC on U1..U4 in discrete "
                       f"time; sim-vehicle's limit), got {args.rate_hz!r}")
    out = output_dir("--out", args.out)
    airframe, gains = load_airframe(), load_gains()
    lockstep = not args.realtime
    # what makes SET_ATTITUDE_TARGET.thrust mean thrust on this autopilot (ArduPilot: GUID_OPTIONS bit 3)
    params = outputs.thrust_setup_params(args.output, autopilots.by_name(args.autopilot))
    # bind our udpin port first (port 0: the kernel picks a free one, no race), then start the vehicle
    # sending to it
    from quadlink.link import MavConnection
    holder: dict = {}

    def tlog_clock_us():                 # the flight's vehicle clock once the flight exists (Flight.tlog_clock_us)
        f = holder.get("flight")
        return f.tlog_clock_us() if f is not None else int(time.time() * 1e6)

    conn = MavConnection("udpin:127.0.0.1:0", 245, 191, tlog=str(out / "flight.tlog"), tlog_clock_us=tlog_clock_us)
    port = conn.local_address[1]
    argv = vehicle_argv(args.autopilot, port, lockstep=lockstep, rate_hz=args.rate_hz)
    cfg = FlyConfig(connect=f"udpin:127.0.0.1:{port}", target=PAPER_STEP, output=args.output,
                    autopilot=args.autopilot, rate_hz=args.rate_hz, hold_s=2.0, min_step_s=RECORD_S,
                    log=str(out / "flight.tlog"), out=str(out), set_params=params, airframe=airframe,
                    gains=gains, quiet=args.quiet)
    print(f"demo: sim-vehicle ({args.autopilot}, {'lockstep' if lockstep else 'real time'}) -> udp 127.0.0.1:"
          f"{port} <- quadlink fly --output {args.output}")
    print(f"demo: the paper's step {list(PAPER_STEP)} (paper frame) = NED (10, -10, -10)")
    flight = Flight(cfg, conn=conn)
    flight._own_conn = True
    holder["flight"] = flight
    veh = start_vehicle(argv, out / "sim_vehicle.log")
    wall0 = time.monotonic()
    try:
        res = flight.run()
    finally:
        stop_vehicle(veh)
    wall = time.monotonic() - wall0
    doc = write_report(res, out, output=args.output, airframe_name=airframe.name,
                       extra={"wall_time_s": wall, "lockstep": lockstep})
    if res.code != 0:
        print(f"demo: flight FAILED: {res.reason} (vehicle log: {out / 'sim_vehicle.log'})", file=sys.stderr)
        return res.code
    offline = offline_metrics(airframe, gains, args.rate_hz)
    flown = {ax: doc.get(ax) for ax in "xyz"}
    rows = {"paper": metrics.PAPER_TABLE_I, "simulate": offline, "flown": flown}
    table = metrics.format_table(rows, title=f"Table I three ways (flown: {args.output} output, {args.autopilot} "
                                             f"personality, {'lockstep' if lockstep else 'real time'})")
    print()
    print(table)
    (out / "table1.txt").write_text(table + "\n")
    (out / "table1.json").write_text(json.dumps({"paper": metrics.PAPER_TABLE_I,
                                                 "simulate": {ax: offline[ax] for ax in "xyz"},
                                                 "flown": flown}, indent=2) + "\n")
    sim_s, wall_s = res.vehicle_between("step", "land"), res.wall_between("step", "land")
    rtf = f" = {sim_s / wall_s:.1f}x real time" if sim_s and wall_s else ""
    print(f"\nstep + hold: {sim_s:.2f} s of vehicle time in {wall_s:.2f} s wall{rtf}; whole run incl. start, "
          f"landing and report {wall:.1f} s wall")
    print(f"final offset from start: {', '.join(f'{k} {v:.3f}' for k, v in doc['final_offset'].items())} m "
          f"(target 10, 10, 10)")
    print(f"report: {out}/metrics.json, table1.txt, internals.npz, internals.csv, flight.tlog, plots")
    return 0
