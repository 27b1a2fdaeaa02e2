"""`quadlink` command line: a thin dispatcher. Each subcommand lives in its own module that provides
`add_parser(subparsers)` (registering its arguments and `set_defaults(run=...)`) and a run function
returning the process exit code. Errors a user can fix exit non-zero with one line naming the bad value.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# subcommand name -> module (each small, one capability, MAVSDK-style)
SUBCOMMANDS = {
    "simulate": "quadlink.cli.simulate",
    "fly": "quadlink.cli.fly",
    "demo": "quadlink.cli.demo",
    "montecarlo": "quadlink.cli.montecarlo",
    "tune": "quadlink.cli.tune",
}


class CliError(Exception):
    """A user error: printed as `quadlink: <message>` and exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse with a one-line error (`quadlink simulate: argument --duration: invalid float value: 'x'`)
    instead of the usage block; `--help` still prints the full usage."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from quadlink import __version__
    parser = OneLineParser(prog="quadlink", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"quadlink {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name, modname in SUBCOMMANDS.items():
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name == modname:      # not written yet: leave it out of the CLI rather than crash
                continue
            raise
        mod.add_parser(sub)
    return parser


def main(argv=None) -> int:
    from quadlink.core.params import ParamError
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return 2
    try:
        return int(args.run(args) or 0)
    except (CliError, ParamError, ValueError) as e:
        print(f"quadlink: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("quadlink: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
