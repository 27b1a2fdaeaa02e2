"""`sim-vehicle`: a simulated quadrotor (the paper's model + SMC) that answers over MAVLink like PX4 or ArduPilot.

Exit codes: 0 clean shutdown (SIGINT/SIGTERM), 2 bad argument / port in use / unreadable file (one line on stderr).
"""
from __future__ import annotations

import argparse
import math
import signal
import sys

from quadlink import autopilots
from quadlink.link import LinkError, parse_endpoint, parse_signing_key
from quadlink.core.params import ParamError, load_airframe, load_gains
from quadlink.core.kinematics import KINEMATICS

from sim_vehicle import backend
from sim_vehicle.inner import INNER_LOOPS
from sim_vehicle.vehicle import DEFAULT_OUTS, Config, Vehicle
from quadlink.control.registry import SELECTABLE


class ArgError(Exception):
    pass


def _home(text: str):
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise ArgError(f"--home must be LAT,LON,ALT (degrees, degrees, metres AMSL), got {text!r}") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)) or abs(lat) > 89 or abs(lon) > 180:
        raise ArgError(f"--home must have |LAT| <= 89, |LON| <= 180 and a finite ALT, got {text!r}")
    return lat, lon, alt


class _Parser(argparse.ArgumentParser):
    def error(self, message):          # one line, exit 2 (argparse prints the whole usage otherwise)
        self.exit(2, f"sim-vehicle: {message} (see --help)\n")


def instance_outs(instance: int) -> tuple:
    """The default links of instance N (PX4 SITL): offboard API port 14540 + N, the GCS port 14550 shared."""
    if instance == 0:
        return DEFAULT_OUTS
    return (f"udpout:127.0.0.1:{14540 + instance}", "udpout:127.0.0.1:14550")


def build_parser() -> argparse.ArgumentParser:
    from quadlink.cli.main import HelpFormatter          # shows each option's default, like quadlink's commands
    p = _Parser(prog="sim-vehicle", description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    p.add_argument("--autopilot", choices=autopilots.names(), default="px4", help="personality (default px4)")
    p.add_argument("--sysid", type=int, default=None,
                   help="MAVLink system id 1..254 (component is always 1; default: instance + 1)")
    p.add_argument("--instance", type=int, default=0, metavar="N",
                   help="PX4 SITL's multi-vehicle convention: system id N + 1, offboard link udpout to port "
                        "14540 + N, GCS link to 14550 for every instance (default 0)")
    p.add_argument("--out", action="append", metavar="URL",
                   help="link (repeatable; replaces the defaults %s). udpin:/udpout:/tcp:/tcpin: or "
                        "udpin:// udpout:// tcpout:// tcpin://" % " ".join(DEFAULT_OUTS))
    p.add_argument("--speedup", type=float, default=1.0, help="simulated time / wall time (0 = as fast as possible)")
    p.add_argument("--lockstep", action="store_true", help="advance time only per offboard setpoint (see docs)")
    p.add_argument("--lockstep-timeout", type=float, default=1.0, metavar="S",
                   help="lockstep: free-run after this many wall seconds without setpoints (default 1)")
    p.add_argument("--airframe", metavar="FILE", help="airframe TOML (default: the bundled OS4)")
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML (default: the paper's)")
    p.add_argument("--home", default=None, metavar="LAT,LON,ALT",
                   help="home position: degrees, degrees, metres AMSL")
    p.add_argument("--rate-hz", type=float, default=250.0, help="onboard control rate and lockstep step (Hz)")
    p.add_argument("--tlog", metavar="FILE", help="write every packet (both directions) as a .tlog")
    p.add_argument("--log", metavar="FILE", help="CSV state log, one row per control period")
    p.add_argument("--signing-key", metavar="HEX|@FILE", help="MAVLink 2 signing key (64 hex chars or @FILE)")
    p.add_argument("--signing-link-id", type=int, default=0, help="signing link id 0..255")
    p.add_argument("--signing-timestamp-file", metavar="FILE",
                   help="persist the signing timestamp here (read at start, written every 30 s and at exit; "
                        "docs/reliability.md)")
    p.add_argument("--max-tcp-clients", type=int, default=8, metavar="N",
                   help="tcpin links: at most N clients at once, more are closed at once (default 8)")
    p.add_argument("--controller", metavar="SYS:COMP",
                   help="the configured offboard controller: only its setpoints and OFFBOARD requests are used "
                        "(default: whoever streams first keeps control while armed; docs/reliability.md)")
    p.add_argument("--position-controller", choices=SELECTABLE, default="smc",
                   help="onboard position controller of the AUTO modes (takeoff, hold, land, RTL, position/velocity "
                        "setpoints): smc (the paper's, default) or pid (PX4-style cascade); --controller is the "
                        "offboard sender's SYS:COMP")
    p.add_argument("--seed", type=int, default=0, help="seed of gusts and sensor noise")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="set a parameter at start (repeatable)")
    p.add_argument("-q", "--quiet", action="store_true", help="no log lines on stderr")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log detail (debug: -v)")
    from quadlink.cli.main import LazyVersion          # the version read only when asked (~25 ms a start)
    p.add_argument("--version", action=LazyVersion, prog="sim-vehicle")
    p.add_argument("--physics", choices=backend.BACKENDS, default="paper",
                   help="the plant: paper (the paper's model, default) or rotorpy (RotorPy's Multirotor and "
                        "its attitude/rate controllers; pip install quadlink[rotorpy]; docs/sim_vehicle.md)")
    p.add_argument("--rotorpy-vehicle", default="hummingbird", metavar="NAME",
                   help="--physics rotorpy: RotorPy's vehicle parameter set (hummingbird, crazyflie, "
                        "crazyfliebrushless, px4_sihsim_quadx, ...)")
    p.add_argument("--rotorpy-param", action="append", metavar="NAME=VALUE",
                   help="--physics rotorpy: override one of the RotorPy vehicle's parameters, e.g. its rate gain "
                        "k_w or attitude gains kp_att, kd_att (repeatable)")
    p.add_argument("--rotorpy-hz", type=float, default=backend.ROTORPY_HZ_DEFAULT, metavar="HZ",
                   help="--physics rotorpy: RotorPy's step rate = the rate of its attitude/rate controllers "
                        "(--rate-hz..1000, default 1000; 250 costs a quarter, fine for the hummingbird)")
    p.add_argument("--inner-loop", choices=INNER_LOOPS, default="autopilot",
                   help="what tracks attitude/rate setpoints: autopilot (the personality's own: PX4's "
                        "AttitudeControl/RateControl/allocator, ArduPilot's AC_AttitudeControl/AP_Motors; default) "
                        "or paper (the paper's attitude SMC, today's twin); docs/sim_vehicle.md")
    p.add_argument("--kinematics", choices=KINEMATICS, default=None,
                   help="the plant's attitude kinematics: rigid (a rigid body's ZYX Euler kinematics; the default "
                        "under the autopilot's inner loop) or paper (the paper's phi' = p, theta' = q, psi' = r; "
                        "the default with --inner-loop paper); docs/sim_vehicle.md")
    p.add_argument("--latency-ms", type=float, default=0.0, metavar="MS",
                   help="estimator latency: telemetry reports the state of MS milliseconds ago (vehicle time)")
    p.add_argument("--noise", type=float, nargs="+", metavar="SIGMA",
                   help="estimator noise, standard deviations POS [m] [VEL [m/s] [ATT [rad] [RATE [rad/s]]]] "
                        "(missing ones 0; seeded by --seed)")
    return p


def make_config(args) -> Config:
    if not 0 <= args.instance <= 253:
        raise ArgError(f"--instance must be in 0..253, got {args.instance}")
    if args.sysid is None:
        args.sysid = args.instance + 1
    if not 1 <= args.sysid <= 254:
        raise ArgError(f"--sysid must be in 1..254, got {args.sysid}")
    if not (math.isfinite(args.speedup) and args.speedup >= 0):
        raise ArgError(f"--speedup must be a finite number >= 0, got {args.speedup}")
    if not (math.isfinite(args.lockstep_timeout) and 0 < args.lockstep_timeout <= 3600):
        # NaN: 'elapsed > nan' is never true, so a lockstep vehicle whose controller died would wait forever; 1e308 s
        # is the same wait: an hour without an answer is a dead controller
        raise ArgError(f"--lockstep-timeout must be a number in (0, 3600] seconds, got {args.lockstep_timeout}")
    if not (math.isfinite(args.rate_hz) and 1 <= args.rate_hz <= 1000):
        raise ArgError(f"--rate-hz must be in 1..1000, got {args.rate_hz}")
    if not 0 <= args.signing_link_id <= 255:
        raise ArgError(f"--signing-link-id must be in 0..255, got {args.signing_link_id}")
    if not 1 <= args.max_tcp_clients <= 1024:
        raise ArgError(f"--max-tcp-clients must be in 1..1024, got {args.max_tcp_clients}")
    if args.signing_timestamp_file and not args.signing_key:
        raise ArgError("--signing-timestamp-file needs --signing-key")
    outs = tuple(args.out) if args.out else instance_outs(args.instance)
    for u in outs:
        parse_endpoint(u)                      # LinkError names the bad value
    if args.kinematics is not None and args.physics == "rotorpy":
        raise ArgError("--kinematics is for --physics paper (RotorPy integrates its own rigid body)")
    rotorpy_params = backend.parse_rotorpy_params(args.rotorpy_param)
    backend.validate(args.physics, args.rotorpy_vehicle, args.airframe, rotorpy_params, args.rotorpy_hz,
                     args.rate_hz)
    if not (math.isfinite(args.latency_ms) and 0.0 <= args.latency_ms <= 2000.0):
        raise ArgError(f"--latency-ms must be in 0..2000, got {args.latency_ms}")
    noise = tuple(args.noise or ())
    if len(noise) > 4 or not all(math.isfinite(v) and 0.0 <= v <= 100.0 for v in noise):
        raise ArgError(f"--noise takes 1 to 4 standard deviations in 0..100 (POS VEL ATT RATE), got {list(noise)}")
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    controller = None
    if args.controller:
        sys_s, sep, comp_s = args.controller.partition(":")
        if not (sep and (sys_s + comp_s).isascii() and sys_s.isdigit() and comp_s.isdigit()     # not '²'
                and 1 <= int(sys_s) <= 255 and 0 <= int(comp_s) <= 255):
            raise ArgError(f"--controller must be SYS:COMP (1..255:0..255), got {args.controller!r}")
        controller = (int(sys_s), int(comp_s))
    return Config(autopilot=args.autopilot, sysid=args.sysid, outs=outs, speedup=args.speedup,
                  lockstep=args.lockstep, gains=load_gains(args.gains),
                  airframe=None if args.physics == "rotorpy" else load_airframe(args.airframe),
                  home=_home(args.home) if args.home else None, rate_hz=args.rate_hz, tlog=args.tlog, log=args.log, signing_key=key,
                  signing_link_id=args.signing_link_id, signing_timestamp_file=args.signing_timestamp_file,
                  max_tcp_clients=args.max_tcp_clients, controller=controller, seed=args.seed, lockstep_timeout_s=args.lockstep_timeout,
                  quiet=args.quiet, physics=args.physics, rotorpy_vehicle=args.rotorpy_vehicle,
                  rotorpy_params=rotorpy_params, rotorpy_hz=args.rotorpy_hz,
                  position_controller=args.position_controller, inner_loop=args.inner_loop, kinematics=args.kinematics,
                  latency_ms=args.latency_ms, noise_sigmas=noise)


def _apply_params(v: Vehicle, items) -> None:
    from sim_vehicle.params import ParamError as PErr
    from quadlink.link import mavlink as ml
    for item in items or ():
        name, sep, val = item.partition("=")
        if not sep:
            raise ArgError(f"--param must be NAME=VALUE, got {item!r}")
        p = v.params.by_name.get(name)
        if p is None:
            raise ArgError(f"--param: unknown parameter {name!r} for {v.pers.name}")
        try:
            value = float(val)
        except ValueError:
            raise ArgError(f"--param {name}: value must be a number, got {val!r}") from None
        try:
            if p.kind == ml.MAV_PARAM_TYPE_INT32:          # typed like a GCS would (PARAM_SET type rules)
                if not math.isfinite(value) or value != int(value):
                    raise ArgError(f"--param {name} is an integer parameter, got {val!r}")
                v.params.set_from_wire(name, v.pers.encode_int(int(value)), ml.MAV_PARAM_TYPE_INT32)
            else:
                v.params.set_from_wire(name, value, ml.MAV_PARAM_TYPE_REAL32)
        except PErr as e:
            raise ArgError(f"--param {e}") from None


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from quadlink.cli.main import setup_logging
    setup_logging(args.verbose, args.quiet)
    try:
        cfg = make_config(args)
        v = Vehicle(cfg)
    except (ArgError, LinkError, ParamError, ValueError) as e:
        print(f"sim-vehicle: {e}", file=sys.stderr)
        return 2
    except OSError as e:          # --tlog/--log in a missing or read-only directory, a port already in use
        print(f"sim-vehicle: {e}", file=sys.stderr)
        return 2
    try:
        _apply_params(v, args.param)
    except ArgError as e:
        v.close()
        print(f"sim-vehicle: {e}", file=sys.stderr)
        return 2

    def _stop(signum, frame):
        v.stop_requested = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    links = ", ".join(f"{ln.endpoint} (local {ln.local_address[0]}:{ln.local_address[1]})" for ln in v.links)
    scope = "loopback only" if all(ln.local_address[0].startswith("127.") for ln in v.links) else \
        "NOT loopback-only: reachable from the network"
    if not cfg.quiet:
        print(f"sim-vehicle: {v.pers.name} quadrotor, system {cfg.sysid} component 1, "
              f"{'lockstep' if cfg.lockstep else f'speed-up {cfg.speedup:g}'}, control {v.rate_hz:g} Hz, "
              f"physics {cfg.physics} {1e6 / v.step_us:g} Hz ({v.params.airframe.name}); links: {links}; {scope}"
              f"{'; signing on' if cfg.signing_key else ''}", file=sys.stderr, flush=True)
    try:
        if cfg.lockstep:
            from sim_vehicle.lockstep import Lockstep
            Lockstep(v, cfg.lockstep_timeout_s).run()
        else:
            v.run_realtime()
    finally:
        if not cfg.quiet:
            print(f"sim-vehicle: stopped: {v.summary()}", file=sys.stderr, flush=True)
        v.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
