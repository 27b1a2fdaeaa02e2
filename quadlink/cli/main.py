"""The `quadlink` command line: a thin dispatcher.

Each subcommand lives in its own module that provides `add_parser(subparsers)` (registering its arguments and
`set_defaults(run=...)`) and a run function returning the process exit code. This module adds what every
subcommand shares: `-v/--verbose` and `-q/--quiet` (the level of the `quadlink` and `sim_vehicle` loggers),
defaults shown in `--help`, and one-line errors that name the subcommand. Errors a user can fix exit 2 with one
line naming the bad value.
"""
from __future__ import annotations

import argparse
import difflib
import importlib
import logging
import sys

DESCRIPTION = ("quadlink: fly a quadrotor with the backstepping sliding-mode controller of the paper -- offline, "
               "or over MAVLink against PX4, ArduPilot or the bundled sim-vehicle.")
EXAMPLES = """\
examples:
  quadlink demo                                     # bundled vehicle + the paper's [10,10,10] step over UDP
  quadlink simulate --target 10 10 10 --out out/sim # offline closed loop, Table I and Figs. 3-4
  quadlink fly --connect udpin:0.0.0.0:14540 --target 10 10 10 --output attitude
  quadlink montecarlo --runs 1000 --vary mass=0.3,inertia=0.3 --wind 3,1 --out out/mc
  quadlink tune --objective settling --runs 12 --out out/tune
  quadlink COMMAND --help                           # the options of one command, with their defaults

docs: README.md and docs/*.md in the source tree (model, control, sim_vehicle, flying real vehicles,
reliability, batch)."""

# subcommand name -> module (each small, one capability, MAVSDK-style)
SUBCOMMANDS = {
    "simulate": "quadlink.cli.simulate",
    "fly": "quadlink.cli.fly",
    "demo": "quadlink.cli.demo",
    "montecarlo": "quadlink.cli.montecarlo",
    "tune": "quadlink.cli.tune",
}

LOGGERS = ("quadlink", "sim_vehicle")


class CliError(Exception):
    """A user error: printed as `quadlink: <message>` and exit code 2."""


def output_dir(option: str, path):
    """Create the output directory `path` (of `option`) now, before any work: a directory that cannot be made or
    written is a one-line CliError naming it, not a traceback after the run (or the flight) it was to record."""
    import os
    from pathlib import Path
    if not str(path).strip():        # '' is Path('.'): the run would silently write into the current directory
        raise CliError(f"{option} {str(path)!r}: empty; give a directory")
    d = Path(path)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CliError(f"{option} {str(path)!r}: cannot create the directory ({e.strerror})") from None
    if not os.access(d, os.W_OK | os.X_OK):
        raise CliError(f"{option} {str(path)!r}: directory not writable")
    return d


def output_file(option: str, path) -> None:
    """The directory of an output file (`option FILE`) must exist and be writable; CliError naming it if not."""
    import os
    from pathlib import Path
    if not str(path).strip():
        raise CliError(f"{option} {str(path)!r}: empty; give a file name")
    parent = Path(path).parent
    if Path(path).is_dir():
        raise CliError(f"{option} {str(path)!r}: is a directory")
    if not (parent.is_dir() and os.access(parent, os.W_OK | os.X_OK)):
        raise CliError(f"{option} {str(path)!r}: directory {str(parent)!r} does not exist or is not writable")


class OneLineParser(argparse.ArgumentParser):
    """argparse with a one-line error (`quadlink simulate: argument --duration: invalid float value: 'x'`)
    instead of the usage block; `--help` still prints the full usage."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the modules' hand-formatted descriptions and appends `(default: X)` to every option whose help
    does not state its default already (booleans and options without a default are left alone)."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if (action.option_strings and d not in (None, False, argparse.SUPPRESS, [], ())
                and "default" not in text.lower() and "%(default)" not in text):
            shown = " ".join(map(str, d)) if isinstance(d, (list, tuple)) else "%(default)s"
            text = f"{text} (default: {shown})" if text else f"(default: {shown})"
        return text


def version_string(prog: str) -> str:
    from quadlink import __version__
    return f"{prog} {__version__} (Python {sys.version.split()[0]})"


class LazyVersion(argparse._VersionAction):
    """--version with its text built when asked: the version comes from the package metadata, whose import
    costs ~25 ms of CPU at every start otherwise. add_argument("--version", action=LazyVersion, prog=NAME)."""

    def __init__(self, option_strings, prog: str = "quadlink", **kw):
        super().__init__(option_strings, **kw)
        self._prog = prog

    def __call__(self, parser, namespace, values, option_string=None):
        self.version = version_string(self._prog)
        super().__call__(parser, namespace, values, option_string)


def add_verbosity(p: argparse.ArgumentParser) -> None:
    """-v/--verbose (repeatable) and -q/--quiet on one parser; an existing --quiet gains the -q spelling."""
    have = p._option_string_actions          # argparse keeps no public view of the registered options
    if "--quiet" in have and "-q" not in have:
        act = have["--quiet"]
        act.option_strings = ["-q", *act.option_strings]
        have["-q"] = act
    elif "--quiet" not in have:
        p.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    if "--verbose" not in have:
        p.add_argument("-v", "--verbose", action="count", default=0, help="more log detail (debug: -v)")


def setup_logging(verbose: int = 0, quiet: bool = False, stream=None) -> None:
    """Our loggers to stderr as plain lines (the libraries log; only the CLIs print results): INFO by default,
    WARNING with -q, DEBUG with -v. Replaces a handler set by an earlier call (tests call main() repeatedly)."""
    level = logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO
    fmt = "%(levelname)s %(name)s: %(message)s" if verbose else "%(message)s"
    for name in LOGGERS:
        log = logging.getLogger(name)
        for h in [h for h in log.handlers if getattr(h, "_quadlink_cli", False)]:
            log.removeHandler(h)
        h = logging.StreamHandler(stream if stream is not None else sys.stderr)
        h.setFormatter(logging.Formatter(fmt))
        h._quadlink_cli = True                # type: ignore[attr-defined]
        log.addHandler(h)
        log.setLevel(level)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole CLI, or with `only` just that subcommand's parser: a `quadlink fly` start does not import the
    other subcommands' modules (montecarlo's numpy, batch engine and executors: ~60 ms of CPU at each of the
    suite's several hundred `quadlink fly` starts)."""
    parser = OneLineParser(prog="quadlink", description=DESCRIPTION, epilog=EXAMPLES,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action=LazyVersion, prog="quadlink")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name, modname in SUBCOMMANDS.items():
        if only is not None and name != only:
            continue
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name == modname:      # not written yet: leave it out of the CLI rather than crash
                continue
            raise
        mod.add_parser(sub)
        sp = sub.choices.get(name)
        if sp is not None:
            sp.formatter_class = HelpFormatter
            add_verbosity(sp)
    return parser


def _subparser(parser: argparse.ArgumentParser, name: str | None):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return a.choices.get(name) if name else None
    return None


def main(argv=None) -> int:
    from quadlink.core.params import ParamError
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv and argv[0] in SUBCOMMANDS else None)
    if argv and not argv[0].startswith("-") and argv[0] not in SUBCOMMANDS:
        close = difflib.get_close_matches(argv[0], list(SUBCOMMANDS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        parser.error(f"unknown command {argv[0]!r} (choose from {', '.join(SUBCOMMANDS)}){hint}")
    args, extra = parser.parse_known_args(argv)
    if extra:                  # name the subcommand whose options were mistyped, not just "quadlink"
        (_subparser(parser, args.command) or parser).error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "run", None):
        parser.print_help()
        return 2
    setup_logging(getattr(args, "verbose", 0), getattr(args, "quiet", False))
    try:
        return int(args.run(args) or 0)
    except (CliError, ParamError, ValueError) as e:
        print(f"quadlink {args.command}: {e}", file=sys.stderr)
        return 2
    except OSError as e:        # a file or directory the run needed (reading or writing): one line, not a traceback
        print(f"quadlink {args.command}: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"quadlink {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
