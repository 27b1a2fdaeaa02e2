"""`quadlink fly`: fly a PX4 / ArduPilot / bundled sim_vehicle with the paper's SMC over MAVLink.

    quadlink fly --connect udpin:0.0.0.0:14540 --target 3 -2 -4 --out out/fly          # NED from the start
    quadlink fly --waypoints square.csv | --plan mission.plan | --mission vehicle
    quadlink fly --target 0 0 -3 --trajectory circle:radius=2,period=8   # climb 3 m, then fly the circle

URLs are pymavlink's (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT) or MAVSDK's
(udpin://, udpout://, tcpout://, tcpin://); see quadlink/link/endpoint.py and docs/flying-real-vehicles.md.
"""
from __future__ import annotations

import argparse
import math
import sys

from quadlink import autopilots
from quadlink.core.frames import flip_vec, yaw_ned_from_paper, yaw_paper_from_ned
from quadlink.paths import Waypoint
from quadlink.offboard.offboard import OUTPUTS
from quadlink.offboard.safety import Fence
from quadlink.control.registry import SELECTABLE


def _param_assignment(text: str):
    name, sep, value = text.partition("=")
    if not sep or not name or len(name) > 16:
        raise argparse.ArgumentTypeError(f"--param expects NAME=VALUE with NAME <= 16 characters, got {text!r}")
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {name}: value {value!r} is not a number") from None
    if not math.isfinite(v):          # before: sent as a NaN PARAM_SET after the heartbeat, refused by the vehicle
        raise argparse.ArgumentTypeError(f"--param {name}: value {value!r} is not a finite number")
    return name, v


def _latency_ms(text: str):
    """--estimator-latency-ms: a number of milliseconds (checked in config_from_args) or "auto"."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--estimator-latency-ms expects MS or auto, got {text!r}") from None


def add_arguments(p) -> None:
    p.add_argument("--connect", default="udpin:0.0.0.0:14540", metavar="URL",
                   help="MAVLink endpoint (default udpin:0.0.0.0:14540, the PX4 SITL offboard port, like MAVSDK)")
    p.add_argument("--target", nargs=3, type=float, metavar=("N", "E", "D"), default=None,
                   help="target relative to the start position [m], in --frame (NED: N E D, so 0 0 -3 is 3 m up); "
                        "required unless a path is given")
    p.add_argument("--frame", choices=("paper", "ned"), default="ned",
                   help="frame of --target/--yaw: ned (N, E, D; default) or paper (x N, y W, z up: the paper's)")
    p.add_argument("--waypoints", metavar="FILE.csv",
                   help="fly the waypoints of a CSV file (header north_m,east_m,down_m[,yaw_deg][,hold_s]; NED "
                        "metres relative to the start), in order")
    p.add_argument("--plan", metavar="FILE.plan", help="fly the mission items of a QGroundControl plan")
    p.add_argument("--mission", choices=("vehicle",), default=None,
                   help="vehicle: download the autopilot's mission (mission protocol) and fly its waypoints")
    p.add_argument("--trajectory", metavar="SPEC",
                   help="circle:radius=R,period=T or figure8:size=A,period=T [,laps=N,ramp=S,down=D,yaw=DEG]: an "
                        "analytic path with exact velocity/acceleration fed forward, relative to where the legs "
                        "before it (--target, waypoints) end")
    p.add_argument("--accept-radius", type=float, default=0.1, metavar="M",
                   help="a target or waypoint is reached within M m (default 0.1)")
    p.add_argument("--yaw", type=float, default=None, metavar="DEG",
                   help="target heading [deg] in --frame (paper: CCW from North; ned: CW from North); "
                        "default: keep the current heading")
    p.add_argument("--output", choices=OUTPUTS, default="attitude",
                   help="attitude (SET_ATTITUDE_TARGET q+thrust), rates (body rates+thrust) or actuator "
                        "(SET_ACTUATOR_CONTROL_TARGET U1..U4; bundled vehicle and PX4 <= 1.13 only)")
    p.add_argument("--autopilot", choices=("auto", *autopilots.names()), default="auto",
                   help="autopilot rules to follow (auto: detected from the HEARTBEAT)")
    p.add_argument("--controller", choices=SELECTABLE, default="smc",
                   help="position controller: smc (the paper's, default) or pid (PX4-style cascade, PX4 defaults)")
    p.add_argument("--rate-hz", type=float, default=250.0, help="controller and telemetry rate (default 250)")
    p.add_argument("--hold", type=float, default=5.0, metavar="S", help="hold at the target for S s (default 5)")
    p.add_argument("--no-land", action="store_true", help="stay at the target (the vehicle's failsafe acts later)")
    p.add_argument("--log", metavar="FILE.tlog", help="write every MAVLink packet sent and received")
    p.add_argument("--out", metavar="DIR", help="write metrics.json, internals.npz/.csv and plots")
    p.add_argument("--stale-s", type=float, default=None,
                   help="telemetry staleness limit (default 0.5 s; 1 s on a lockstep vehicle)")
    p.add_argument("--fence-box", type=float, default=50.0, metavar="M",
                   help="refuse targets more than M m from the start horizontally (default 50)")
    p.add_argument("--ceiling", type=float, default=30.0, metavar="M",
                   help="refuse targets more than M m above the start (default 30)")
    p.add_argument("--hover-throttle", type=float, default=None,
                   help="override the hover throttle read from MPC_THR_HOVER / MOT_THST_HOVER; with --output actuator "
                        "the throttle channel is scaled by it too (without it: the airframe's own curve)")
    p.add_argument("--param", action="append", default=[], type=_param_assignment, metavar="NAME=VALUE",
                   help="PARAM_SET before arming, verified by its echo (e.g. GUID_OPTIONS=8); repeatable")
    p.add_argument("--nogps", action="store_true", help="ArduPilot: fly in GUIDED_NOGPS instead of GUIDED")
    p.add_argument("--no-plots", action="store_true", help="with --out: metrics and internals only, no figures")
    p.add_argument("--airframe", metavar="TOML", help="airframe file (default: the bundled OS4)")
    p.add_argument("--gains", metavar="TOML|NAME", default=None,
                   help="gains file, or a bundled set by name: paper, tuned, robust, robust_inner (default: the "
                        "robust law (eso) tuned for the population of what is between it and the rotors: robust "
                        "for --output actuator (perturbed vehicles), robust_inner for attitude/rates (also tuned "
                        "through PX4/ArduPilot inner loops, fast and slow); docs/control.md)")
    p.add_argument("--law", metavar="NAME", default=None,
                   help="sliding law (default: the gains file's): paper | integral | st | eso | integral-eso | st-eso")
    p.add_argument("--source-system", type=int, default=245, help="our MAVLink system id (default 245)")
    p.add_argument("--signing-key", metavar="HEX|@FILE",
                   help="MAVLink 2 signing key (64 hex characters, or @FILE): sign everything we send")
    p.add_argument("--signing-link-id", type=int, default=0, help="signing link id 0..255 (default 0)")
    p.add_argument("--require-signing", action="store_true",
                   help="refuse unsigned telemetry (needs --signing-key; badly signed input is refused whenever "
                        "a key is given)")
    p.add_argument("--signing-timestamp-file", metavar="FILE",
                   help="persist the signing timestamp here (read at start, written every 30 s and at exit)")
    p.add_argument("--resume", action="store_true",
                   help="take over a vehicle that is already flying (e.g. after a controller restart): no arming, "
                        "the controller starts from the current state; --target is relative to where it is")
    p.add_argument("--max-rtt-ms", type=float, default=150.0,
                   help="abort (land) when the TIMESYNC round trip exceeds this (default 150, 0 = off; "
                        "docs/reliability.md has the measured loss x delay grid)")
    p.add_argument("--min-step-s", type=float, default=0.0, help=argparse_suppress())
    p.add_argument("--heartbeat-timeout", type=float, default=15.0, metavar="S",
                   help="give up if no autopilot HEARTBEAT arrives within S seconds (default 15)")
    p.add_argument("--quiet", action="store_true", help="no per-transition log lines")
    # control clock and inner-loop compensation (docs/flying-real-vehicles.md, "Control loop")
    p.add_argument("--clock", choices=("auto", "frames", "wall"), default="auto",
                   help="auto (default): one tick per frame of a lockstep bundled vehicle, else a fixed-rate loop "
                        "on the vehicle's time base with latency compensation (wall)")
    p.add_argument("--telemetry-hz", type=float, default=None, metavar="HZ",
                   help="ATTITUDE/LOCAL_POSITION_NED rate to request (default: --rate-hz)")
    p.add_argument("--min-tick-ratio", type=float, default=0.5, metavar="R",
                   help="tick-rate watchdog: land when under R x --rate-hz for 1.5 s (default 0.5, 0 = off)")
    p.add_argument("--inner-model", choices=("auto", "off"), default="auto",
                   help="auto (default): model the autopilot's attitude/rate response from its parameters and "
                        "delay the position reference by it; off: assume the paper's attitude loop")
    p.add_argument("--xy-predictor", type=float, default=0.0, metavar="SIGMA",
                   help="attitude/rates: > 0 = the x/y feedback acts on the state predicted over the inner-loop lag "
                        "from the commands already sent, its gains x SIGMA in place of the phase-margin cut "
                        "(offboard/lagpredict.py; default 0 = off)")
    p.add_argument("--no-hover-estimate", action="store_true",
                   help="do not correct the thrust scale in flight (default: estimate it, like PX4's MPC_USE_HTE)")
    p.add_argument("--estimator-latency-ms", type=_latency_ms, default=0.0, metavar="MS|auto",
                   help="the autopilot's state estimate is MS older than its message stamps (an estimator without "
                        "PX4 EKF2's / ArduPilot EKF3's output predictor): each tick propagates it MS further with the "
                        "setpoints sent (default 0); auto: identify the delay in flight from the setpoints sent and "
                        "the samples that answer them (offboard/delayest.py)")
    p.add_argument("--freeze-hold", type=float, default=None, metavar="S",
                   help="attitude/rates: keep every setpoint safe to hold S seconds (a freeze of quadlink; the "
                        "autopilot flies the last one) and still stop within --freeze-margin of the target "
                        "(default 0.6 for attitude/rates, 0 = off)")
    p.add_argument("--freeze-margin", type=float, default=0.5, metavar="M",
                   help="the distance past the target a held setpoint may carry the vehicle (default 0.5 m)")
    p.add_argument("--freeze-measured-stop", action="store_true",
                   help="attitude: judge the x/y hold of a freeze on the measured state only -- no hold limit on the "
                        "raw x/y reference, the command's stop timed from the measured climb "
                        "(offboard/measuredstop.py; default off)")
    p.add_argument("--freeze-speed-bound", action="store_true",
                   help="rates: bound a held braking rate by the speed a freeze would take off beyond the plan's "
                        "braking, where the path climbs or descends (offboard/heldspeed.py; default off)")
    p.add_argument("--freeze-climb-brake-cap", action=argparse.BooleanOptionalAction, default=True,
                   help="attitude/rates: cut a climb's braking beyond the plan's to what a freeze may hold without "
                        "falling more than --freeze-margin below the target (offboard/heldbrake.py; default: on)")
    p.add_argument("--freeze-climb-profile", action=argparse.BooleanOptionalAction, default=None,
                   help="attitude/rates: cap a climb's plan near its top to what a freeze may hold -- a braking tail "
                        "whose held fall stays within --freeze-margin and, on the rates output, the speed a held "
                        "command may coast with (offboard/climbhold.py; not through RotorPy's torque-law inversion; "
                        "default: on; on the attitude output --freeze-climb-brake-cap counts the tail's braking only "
                        "in a fast climb on a trusted thrust map, offboard/climbtrust.py)")
    p.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="run the real-time control loop at SCHED_FIFO priority N (1-99; needs the privilege; "
                        "default 0 = normal priority)")
    p.add_argument("--switch", choices=("auto", "sign", "sat", "tanh"), default="auto",
                   help="switching function; auto (default): the gains file's for --output actuator, sat "
                        "(smooth, no sign chatter on real motors) for attitude/rates")


# the default gains per output: the robust law tuned for the population it flies (quadlink/gains/NAME.toml):
# actuator -- perturbed vehicles with the paper's attitude SMC; attitude/rates -- the same plus the population
# of autopilot inner loops between the setpoint and the rotors (quadlink/studies/innergains.py)
DEFAULT_GAINS = {"actuator": "robust", "attitude": "robust_inner", "rates": "robust_inner"}


def default_gains(output: str):
    """The Gains `quadlink fly --output OUTPUT` flies without --gains (smooth switching for attitude/rates)."""
    from quadlink.core.params import load_gains
    g = load_gains(DEFAULT_GAINS[output])
    return g if output == "actuator" or g.function != "sign" else g.replace(function="sat")


def argparse_suppress():
    import argparse
    return argparse.SUPPRESS


def add_parser(subparsers) -> None:
    import argparse
    p = subparsers.add_parser("fly", help="fly a MAVLink vehicle with the SMC (offboard)", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(run=run)


MIN_RATE_HZ, MAX_RATE_HZ = 2.0, 1000.0        # --rate-hz (sim-vehicle's physics runs at 1 kHz)
MAX_STALE_S = 10.0                             # --stale-s (PX4 lands on offboard loss after COM_OF_LOSS_T, 1 s)

NEEDS_TARGET = ("fly needs a target: --target N E D (NED metres from the start, e.g. 0 0 -3 is 3 m up), "
                "--waypoints FILE.csv, --plan FILE.plan, --mission vehicle or --trajectory SPEC")


def _paths(args):
    """(waypoints, trajectory, label) from the path options; PathError (a ValueError) on a bad file or spec."""
    from quadlink.paths import load_plan, load_waypoints_csv, parse_trajectory
    sources = [n for n, v in (("--waypoints", args.waypoints), ("--plan", args.plan), ("--mission", args.mission))
               if v]
    if len(sources) > 1:
        raise ValueError(f"give one of --waypoints, --plan, --mission (got {', '.join(sources)})")
    if sources and args.target is not None:
        raise ValueError(f"--target and {sources[0]} exclude each other (the path's first waypoint is the target)")
    wps: tuple = ()
    if args.waypoints:
        wps = tuple(load_waypoints_csv(args.waypoints))
    elif args.plan:
        wps = tuple(load_plan(args.plan))
    traj = parse_trajectory(args.trajectory) if args.trajectory else None
    if not sources and args.target is None and traj is None:
        raise ValueError(NEEDS_TARGET)
    return wps, traj, (args.trajectory or "")


def config_from_args(args):
    """FlyConfig from the parsed options; every check happens here, before anything is opened or sent."""
    from quadlink.offboard.flight import FlyConfig
    from quadlink.core.params import load_airframe
    if args.target is not None and not all(math.isfinite(v) for v in args.target):
        raise ValueError(f"--target must be three finite numbers, got {' '.join(f'{v:g}' for v in args.target)}")
    from quadlink.paths.waypoints import MAX_ABS_YAW_DEG
    if args.yaw is not None and not (math.isfinite(args.yaw) and abs(args.yaw) <= MAX_ABS_YAW_DEG):
        raise ValueError(f"--yaw must be a finite number within +-{MAX_ABS_YAW_DEG:g} degrees, got {args.yaw!r}")
    if not (math.isfinite(args.accept_radius) and args.accept_radius > 0):
        raise ValueError(f"--accept-radius must be a finite number > 0, got {args.accept_radius!r}")
    from quadlink.link.endpoint import parse_endpoint
    parse_endpoint(args.connect)            # LinkError (a ValueError): exit 2 before anything is opened
    # 1e-300 Hz made SET_MESSAGE_INTERVAL's interval 1e306 us: an internal error (OverflowError) in configure;
    # at 2 Hz the default staleness limit (0.5 s) is already reached between samples; no autopilot streams > 1 kHz
    if args.telemetry_hz is not None and not (math.isfinite(args.telemetry_hz)
                                              and MIN_RATE_HZ <= args.telemetry_hz <= MAX_RATE_HZ):
        raise ValueError(f"--telemetry-hz must be in {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g} Hz, got {args.telemetry_hz!r}")
    # 0.001 or 1e6 flew 120 s of vehicle time without reaching the target (exit 1): below ~2 Hz PX4's offboard
    # loss (COM_OF_LOSS_T 1 s) fires between setpoints; above 1 kHz there is no telemetry to close the loop on
    if not (math.isfinite(args.rate_hz) and MIN_RATE_HZ <= args.rate_hz <= MAX_RATE_HZ):
        raise ValueError(f"--rate-hz must be in {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g} Hz, got {args.rate_hz!r}")
    if not 0 <= args.rt_priority <= 99:
        raise ValueError(f"--rt-priority must be in 0..99, got {args.rt_priority}")
    if args.freeze_hold is not None and not (math.isfinite(args.freeze_hold) and 0 <= args.freeze_hold <= 5):
        raise ValueError(f"--freeze-hold must be in 0..5 s, got {args.freeze_hold!r}")
    if args.estimator_latency_ms != "auto" and not (math.isfinite(args.estimator_latency_ms)
                                                    and 0 <= args.estimator_latency_ms <= 200):
        raise ValueError(f"--estimator-latency-ms must be in 0..200 ms, got {args.estimator_latency_ms!r}")
    if not (math.isfinite(args.xy_predictor) and 0 <= args.xy_predictor <= 5):
        raise ValueError(f"--xy-predictor must be in 0..5, got {args.xy_predictor!r}")
    if not (math.isfinite(args.freeze_margin) and args.freeze_margin > 0):
        raise ValueError(f"--freeze-margin must be > 0 m, got {args.freeze_margin!r}")
    if not (math.isfinite(args.min_tick_ratio) and 0 <= args.min_tick_ratio <= 1):
        raise ValueError(f"--min-tick-ratio must be in 0..1, got {args.min_tick_ratio!r}")
    for name, v in (("--rate-hz", args.rate_hz), ("--hold", args.hold), ("--stale-s", 0.5 if args.stale_s is None else args.stale_s),
                    ("--fence-box", args.fence_box), ("--ceiling", args.ceiling),
                    ("--heartbeat-timeout", args.heartbeat_timeout), ("--min-step-s", args.min_step_s)):
        # a NaN geofence would compare False against every target: the fence would silently be off
        zero_ok = name in ("--hold", "--min-step-s", "--ceiling")
        if not (math.isfinite(v) and v >= 0) or (not zero_ok and v == 0):
            raise ValueError(f"{name} must be a finite number {'>=' if zero_ok else '>'} 0, got {v!r}")
    # a radius wider than the geofence box: every target "reached" at once (the leg reported arrived where it
    # started); a staleness limit of hours: the controller flying blind on the last sample
    if args.accept_radius > args.fence_box:
        raise ValueError(f"--accept-radius must be <= --fence-box ({args.fence_box:g} m), got {args.accept_radius!r}")
    if args.stale_s is not None and args.stale_s > MAX_STALE_S:
        raise ValueError(f"--stale-s must be <= {MAX_STALE_S:g} s (the controller would fly blind on the last "
                         f"sample), got {args.stale_s!r}")
    if args.hover_throttle is not None and not (math.isfinite(args.hover_throttle)
                                                and 0.05 <= args.hover_throttle <= 0.95):
        raise ValueError(f"--hover-throttle must be in 0.05..0.95 (normalized thrust at hover), "
                         f"got {args.hover_throttle!r}")
    if not 1 <= args.source_system <= 255:
        raise ValueError(f"--source-system must be a MAVLink system id in 1..255, got {args.source_system}")
    key = None
    if args.signing_key:
        from quadlink.link import parse_signing_key
        key = parse_signing_key(args.signing_key)        # LinkError (a ValueError) never contains the key
    if args.require_signing and key is None:
        raise ValueError("--require-signing needs --signing-key")
    if args.signing_timestamp_file and key is None:
        raise ValueError("--signing-timestamp-file needs --signing-key")
    if not 0 <= args.signing_link_id <= 255:
        raise ValueError(f"--signing-link-id must be in 0..255, got {args.signing_link_id}")
    if not (math.isfinite(args.max_rtt_ms) and args.max_rtt_ms >= 0):
        raise ValueError(f"--max-rtt-ms must be a finite number >= 0, got {args.max_rtt_ms!r}")
    # files written during or after the flight: refused now, not by a traceback at the first packet (--log) or
    # after the landing (--out)
    from quadlink.cli.main import output_dir, output_file
    if args.log:
        output_file("--log", args.log)
    if args.signing_timestamp_file:
        output_file("--signing-timestamp-file", args.signing_timestamp_file)
    if args.out:
        output_dir("--out", args.out)
    # the target or path last: an option's own error names that option first
    wps, traj, traj_label = _paths(args)
    target = tuple(args.target) if args.target is not None else (0.0, 0.0, 0.0)
    yaw = None if args.yaw is None else math.radians(args.yaw)
    if args.frame == "ned":
        target = flip_vec(target)
        yaw = None if yaw is None else yaw_paper_from_ned(yaw)
    if traj is not None and args.target is not None:
        # --target then --trajectory: the target is the first leg (e.g. the climb), the path starts there
        wps = wps + (Waypoint(*flip_vec(target), yaw_deg=None if yaw is None else
                              math.degrees(yaw_ned_from_paper(yaw)), hold_s=args.hold),)
    return FlyConfig(signing_key=key, signing_link_id=args.signing_link_id, require_signing=args.require_signing,
                     signing_timestamp_file=args.signing_timestamp_file,
                     resume=args.resume, max_rtt_s=args.max_rtt_ms / 1000.0,
                     heartbeat_timeout_s=args.heartbeat_timeout, connect=args.connect, target=target, yaw_rad=yaw, output=args.output,
                     controller=args.controller,
                     autopilot=args.autopilot, rate_hz=args.rate_hz, hold_s=args.hold, land=not args.no_land,
                     log=args.log, out=args.out, stale_s=args.stale_s,
                     fence=Fence(box_m=args.fence_box, ceiling_m=args.ceiling),
                     hover_throttle=args.hover_throttle, set_params=tuple(args.param),
                     min_step_s=args.min_step_s, source_system=args.source_system, gps=not args.nogps,
                     airframe=load_airframe(args.airframe), gains=_gains(args), quiet=args.quiet,
                     clock=args.clock, telemetry_hz=args.telemetry_hz, min_tick_ratio=args.min_tick_ratio,
                     inner_model=args.inner_model, hover_estimate=not args.no_hover_estimate,
                     xy_predictor=args.xy_predictor, estimator_latency_auto=args.estimator_latency_ms == "auto",
                     estimator_latency_s=0.0 if args.estimator_latency_ms == "auto" else args.estimator_latency_ms / 1e3,
                     rt_priority=args.rt_priority, freeze_hold_s=args.freeze_hold,
                     freeze_margin_m=args.freeze_margin, freeze_measured_stop=args.freeze_measured_stop,
                     freeze_speed_bound=args.freeze_speed_bound,
                     freeze_climb_brake_cap=args.freeze_climb_brake_cap,
                     freeze_climb_profile=args.freeze_climb_profile,
                     waypoints=wps, trajectory=traj, trajectory_label=traj_label,
                     mission=args.mission, arrive_tol_m=args.accept_radius)


def _gains(args):
    """The gains file, with the switching function of --switch (auto: smooth for attitude/rates)."""
    from quadlink.core.params import load_gains
    g = load_gains(args.gains if args.gains is not None else DEFAULT_GAINS[args.output])
    if args.law is not None:
        from quadlink.control.laws import check_law
        g = g.replace(law=check_law(args.law))
    fn = args.switch
    if fn == "auto":
        fn = g.function if args.output == "actuator" or g.function != "sign" else "sat"
    return g if fn == g.function else g.replace(function=fn)


def run(args) -> int:
    from quadlink.offboard.flight import Flight
    cfg = config_from_args(args)
    res = Flight(cfg).run()
    return finish(res, cfg, out=sys.stdout, plots=not getattr(args, "no_plots", False))


def finish(res, cfg, out=sys.stdout, plots: bool = True) -> int:
    """Write the report (if --out) and print the outcome; returns the exit code."""
    if cfg.out:
        from quadlink.offboard.report import write_report
        try:
            doc = write_report(res, cfg.out, output=cfg.output, airframe_name=cfg.airframe.name, plots=plots)
        except Exception as e:          # a report problem must not hide the flight's own outcome
            print(f"quadlink fly: could not write the report to {cfg.out}: {e}", file=sys.stderr)
        else:
            if res.t_step_s is not None and "x" in doc:
                for ax in ("x", "y", "z"):
                    m = doc.get(ax) or {}
                    print(f"  {ax}: " + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                                                   for k, v in m.items()), file=out)
            for leg in doc.get("legs") or []:
                extra = (f", tracking RMS {leg['tracking_rms_m']} m, max {leg['max_error_m']} m"
                         if leg.get("tracking_rms_m") is not None else
                         f", arrived after {leg['time_to_arrive_s']} s" if leg.get("time_to_arrive_s") is not None
                         else "")
                print(f"  leg {leg['leg']} ({leg['kind']}{' ' + leg['label'] if leg['label'] else ''}): NED "
                      f"{tuple(leg['target_ned_m'])}{extra}, held {leg['hold_s']} s", file=out)
            print(f"report: {cfg.out}/metrics.json, internals.npz, internals.csv", file=out)
    if res.code == 0:
        print(f"quadlink fly: {res.reason}", file=out)
    else:
        print(f"quadlink fly: FAILED: {res.reason}", file=sys.stderr)
    return res.code
