"""`quadlink simulate`: the offline closed loop (no networking) and the paper's Table I, three ways.

    quadlink simulate --target 10 10 10 --duration 20 --out out/simulate

Runs the corrected SMC cascade on the corrected model (paper frame, z up) from rest at the origin, prints
Table I with the paper's values, ours and the time-optimal (bang-bang) bound side by side, and writes
metrics.json, positions.png, euler.png and controls.png to --out. `--as-printed` runs the paper's laws
exactly as printed; they diverge, which is reported ("diverged at t=...") with exit code 0 and null
metrics, because showing it is the point.
"""
from __future__ import annotations

import json
import math
import sys
import time

from quadlink.cli.main import CliError, output_dir
from quadlink.control.registry import SELECTABLE, has_own_gains
from quadlink.control.laws import LAW_HELP, LAW_NAMES

SWITCHES = ("sign", "sat", "tanh")
REFERENCES = ("shaped", "step")
AS_PRINTED = {"all": True, "altitude": "altitude", "attitude": "attitude"}
MIXERS = ("attitude_priority", "clip")
CONTROLLERS = SELECTABLE              # quadlink.control.registry: smc, pid


def add_parser(subparsers):
    p = subparsers.add_parser(
        "simulate", help="offline closed loop: reproduce the paper's Table I and Figs. 3-4",
        description=__doc__.splitlines()[0])
    # numbers are parsed by us (not argparse) so a bad value is one line naming it, like every other error
    p.add_argument("--target", nargs=3, metavar=("X", "Y", "Z"), default=["10", "10", "10"],
                   help="target position [m], paper frame (z up); default 10 10 10 (the paper's)")
    p.add_argument("--duration", metavar="S", default="20", help="simulated time [s] (default 20)")
    p.add_argument("--airframe", metavar="FILE", help="airframe TOML (default: bundled OS4)")
    p.add_argument("--gains", metavar="FILE|NAME",
                   help="gains TOML, or a bundled set by name: paper (default, Table I), tuned, robust")
    p.add_argument("--law", metavar="NAME", help=f"sliding law (default: the gains file's, paper): {LAW_HELP}")
    p.add_argument("--switch", metavar="|".join(SWITCHES),
                   help="switching function (default: the gains file's, i.e. sign as in the paper)")
    p.add_argument("--boundary-layer", metavar="PHI", help="boundary-layer width for sat/tanh")
    p.add_argument("--as-printed", nargs="?", const="all", metavar="all|altitude|attitude",
                   help="use the paper's control laws exactly as printed (all, or only one loop)")
    p.add_argument("--reference", metavar="|".join(REFERENCES),
                   help="shaped (default) or the paper's raw step (default with --as-printed)")
    p.add_argument("--controller", metavar="|".join(CONTROLLERS), default="smc",
                   help="controller of the run behind metrics.json and the figures: smc (the paper's, default) or "
                        "pid (PX4-style cascade, PX4 defaults); Table I shows both")
    p.add_argument("--rate-hz", default="250", metavar="HZ", help="controller rate (default 250)")
    p.add_argument("--physics-hz", default="1000", metavar="HZ",
                   help="RK4 physics rate, an integer multiple of --rate-hz (default 1000)")
    p.add_argument("--yaw-deg", default="0", metavar="DEG", help="yaw target [deg] (default 0)")
    p.add_argument("--mixer", metavar="|".join(MIXERS), default="attitude_priority",
                   help="mixer saturation mode (default attitude_priority)")
    p.add_argument("--out", metavar="DIR", default="out/simulate", help="output directory (default out/simulate)")
    p.add_argument("--no-plots", action="store_true", help="write metrics.json only")
    p.set_defaults(run=run)

    def one_line_error(message):       # argparse's own errors (e.g. two values for --target) in one line too
        print(f"quadlink simulate: {message} (see quadlink simulate --help)", file=sys.stderr)
        sys.exit(2)
    p.error = one_line_error
    return p


MAX_TICKS = 1_000_000          # control steps of one run (4,000 s at 250 Hz); beyond it a typo, not a study
MAX_SUBSTEPS = 1000            # physics steps per control step (--physics-hz / --rate-hz)
MAX_ABS_TARGET_M = 10_000.0    # as sim_vehicle's setpoints; 1e308 overflowed the metrics ('Numerical result out of range')


def _number(option: str, text, *, positive: bool = False) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise CliError(f"{option}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise CliError(f"{option}: {text!r} is not a finite number")
    if positive and v <= 0:
        raise CliError(f"{option}: {text!r} must be > 0")
    return v


def _choice(option: str, value, choices):
    if value is not None and value not in choices:
        raise CliError(f"{option}: {value!r} is not one of {', '.join(choices)}")
    return value


def run(args) -> int:
    from quadlink.analysis import bangbang, metrics
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.sim.closedloop import simulate

    target = tuple(_number("--target", v) for v in args.target)
    duration = _number("--duration", args.duration, positive=True)
    rate_hz = _number("--rate-hz", args.rate_hz, positive=True)
    physics_hz = _number("--physics-hz", args.physics_hz, positive=True)
    yaw_deg = _number("--yaw-deg", args.yaw_deg)
    from quadlink.paths.waypoints import MAX_ABS_YAW_DEG
    if abs(yaw_deg) > MAX_ABS_YAW_DEG:
        raise CliError(f"--yaw-deg {args.yaw_deg!r}: must be within +-{MAX_ABS_YAW_DEG:g} degrees")
    _choice("--switch", args.switch, SWITCHES)
    _choice("--reference", args.reference, REFERENCES)
    _choice("--as-printed", args.as_printed, tuple(AS_PRINTED))
    _choice("--mixer", args.mixer, MIXERS)
    _choice("--controller", args.controller, CONTROLLERS)
    _choice("--law", args.law, LAW_NAMES)
    if max(abs(v) for v in target) > MAX_ABS_TARGET_M:
        raise CliError(f"--target: {' '.join(map(str, args.target))!r}: each coordinate must be within "
                       f"+-{MAX_ABS_TARGET_M:g} m")
    n_sub = physics_hz / rate_hz
    if abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
        raise CliError(f"--physics-hz: {args.physics_hz!r} is not an integer multiple of --rate-hz {args.rate_hz!r}")
    if n_sub > MAX_SUBSTEPS:
        raise CliError(f"--physics-hz: {args.physics_hz!r} is {n_sub:g} physics steps per control step "
                       f"(--rate-hz {args.rate_hz!r}); at most {MAX_SUBSTEPS}")
    if duration * rate_hz > MAX_TICKS:
        raise CliError(f"--duration: {args.duration!r} at --rate-hz {args.rate_hz!r} is {duration * rate_hz:g} "
                       f"control steps; at most {MAX_TICKS:,} ({MAX_TICKS / rate_hz:g} s at this rate)")
    out = output_dir("--out", args.out)

    af = load_airframe(args.airframe)
    g = load_gains(args.gains)
    if args.switch:
        g = g.replace(function=args.switch)
    if args.boundary_layer is not None:
        g = g.replace(boundary_layer=_number("--boundary-layer", args.boundary_layer, positive=True))
    if args.law:
        g = g.replace(law=args.law)
    as_printed = AS_PRINTED[args.as_printed] if args.as_printed else False

    common = dict(yaw_rad=math.radians(yaw_deg), rate_hz=rate_hz, physics_hz=physics_hz, mixer_mode=args.mixer)
    smc_label = "as-printed" if as_printed else "smc"

    def run_controller(name):
        if has_own_gains(name):           # its own defaults; --gains/--law/--reference/--as-printed are the SMC's
            return simulate(af, None, target, duration, controller=name, **common)
        return simulate(af, g, target, duration, as_printed=as_printed, reference=args.reference, **common)

    t0 = time.perf_counter()
    res = run_controller(args.controller)
    wall = time.perf_counter() - t0
    m = metrics.sim_metrics(res)
    other = "pid" if args.controller == "smc" else "smc"
    m_other = metrics.sim_metrics(run_controller(other))
    by_name = {args.controller: m, other: m_other}
    bb = bangbang.bounds(af, g.tilt_max_deg, target)
    ours_label = smc_label if args.controller == "smc" else "pid"

    doc = {ax: {k: m[ax][k] for k in ("rise_time_s", "overshoot_pct", "settling_time_s", "peak_time_s",
                                      "final_error")} for ax in "xyz"}
    doc.update({
        "diverged": m["diverged"], "notes": m["notes"], "peak_tilt_deg": m["peak_tilt_deg"],
        "chattering": m["chattering"],
        "controller": args.controller,
        "controllers": {("as_printed" if k == "smc" and as_printed else k):
                        {ax: {q: v[ax][q] for q in ("rise_time_s", "overshoot_pct", "settling_time_s")} for ax in "xyz"}
                        | {"diverged": v["diverged"], "peak_tilt_deg": v["peak_tilt_deg"]}
                        for k, v in by_name.items()},
        "paper": metrics.PAPER_TABLE_I,
        "bang_bang": {ax: {k: bb[ax][k] for k in ("rise_time_s", "overshoot_pct", "settling_time_s", "arrival_s")}
                      for ax in "xyz"} | {"limits_m_s2": bb["limits"]},
        "config": {"target_m": list(target), "duration_s": duration, "simulated_s": m["duration_s"],
                   "airframe": af.name, "airframe_file": args.airframe, "gains_file": args.gains,
                   "switch": g.function, "boundary_layer": g.boundary_layer, "law": g.law,
                   "as_printed": args.as_printed or False,
                   "reference": args.reference or ("step" if as_printed else "shaped"),
                   "rate_hz": rate_hz, "physics_hz": physics_hz, "yaw_deg": yaw_deg, "mixer": args.mixer,
                   "thrust_to_weight": af.thrust_to_weight, "tilt_max_deg": g.tilt_max_deg,
                   "frame": "paper (world z up, NWU; body FLU)"},
        "wall_s": wall, "real_time_factor": m["duration_s"] / wall if wall > 0 else None,
    })
    from quadlink.analysis.jsonsafe import finite_or_null
    (out / "metrics.json").write_text(json.dumps(finite_or_null(doc), indent=2) + "\n")
    paths = {}
    if not args.no_plots:
        from quadlink.analysis.plots import write_sim_figures
        paths = write_sim_figures(out, res, omega_max=af.omega_max_rad_s,
                                  title_suffix=f"[{ours_label}, {g.function}]")

    lim = bb["limits"]
    print(f"quadlink simulate: {af.name} (T/W {af.thrust_to_weight:.2f}), controller {args.controller}, "
          f"target {list(target)} m, "
          f"{m['duration_s']:.2f} s simulated in {wall:.2f} s ({doc['real_time_factor']:.0f}x real time), "
          + (f"smc: switch={g.function}, law={g.law}, {doc['config']['reference']} reference"
             + (f", laws AS PRINTED ({args.as_printed})" if as_printed else "") + "; pid: PX4 defaults"))
    print(metrics.format_table({"paper": metrics.PAPER_TABLE_I, smc_label: by_name["smc"], "pid": by_name["pid"],
                                "bang-bang": bb},
                               title="Table I (rise 10-90 %, peak overshoot, settling 2 % band; '-' = never)"))
    print(f"bang-bang: point mass, instant attitude, up {lim['up_m_s2']:.2f} m/s^2 (T_max/m - g), down "
          f"{lim['down_m_s2']:.2f} (g), horizontal {lim['horizontal_m_s2']:.2f} (g tan {g.tilt_max_deg:g} deg, "
          f"altitude hold; x and y share it along the straight line); settling = lower bound, "
          f"arrival x/y {bb['x']['arrival_s']:.2f} s, z {bb['z']['arrival_s']:.2f} s")
    ch = m["chattering"]
    print("chattering: sign flips/s " + ", ".join(f"{k} {v:.0f}" for k, v in ch["sign_flips_per_s"].items())
          + "; RMS dU/dt " + ", ".join(f"{k} {v:.3g}" for k, v in ch["rms_dU_dt"].items())
          + f"; peak tilt {m['peak_tilt_deg']:.1f} deg")
    for name, mm in by_name.items():
        for note in mm["notes"]:
            print(f"{name}: {note}" if name != args.controller else note)
    print(f"wrote {out / 'metrics.json'}" + "".join(f", {p}" for p in paths.values()))
    return 0
