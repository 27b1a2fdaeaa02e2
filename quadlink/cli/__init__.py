"""The command line: `quadlink.cli.main` dispatches to one module per subcommand (simulate, fly, demo,
montecarlo, tune) and `procs` starts and stops child processes (the demo's sim-vehicle)."""
from quadlink.cli.main import main

__all__ = ["main"]
