"""The command-line surface a new user meets (issue 13): help that opens with what the program is and examples,
every option documented with its default, errors that name the subcommand, --version on both programs,
-v/-q on every command, and progress at least once a second on long work. In-process: no sockets."""
from __future__ import annotations

import argparse
import io
import logging
import time

import pytest

import quadlink
from quadlink.cli import main as cli_main
from quadlink.cli.main import SUBCOMMANDS, build_parser, setup_logging
from quadlink.studies.executor import Progress
from sim_vehicle import cli as sim_cli


def _subparsers(parser):
    (act,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return act.choices


def _options(parser):
    return [a for a in parser._actions if a.option_strings and not isinstance(a, (argparse._HelpAction,
                                                                                   argparse._VersionAction))]


def test_top_level_help_opens_with_a_description_and_examples(capsys):
    with pytest.raises(SystemExit) as e:
        cli_main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    desc = out.split("\n\n")[1]
    assert desc.startswith("quadlink: fly a quadrotor") and "MAVLink" in desc
    assert "examples:" in out and "quadlink demo" in out and "quadlink fly --connect" in out
    assert "thin dispatcher" not in out                  # not the developer docstring


@pytest.mark.parametrize("name", list(SUBCOMMANDS))
def test_every_option_has_help_and_shows_its_default(name):
    sp = _subparsers(build_parser())[name]
    text = sp.format_help()
    for a in _options(sp):
        assert a.help, (name, a.option_strings)
        if a.help == argparse.SUPPRESS:                  # hidden on purpose (test hooks)
            continue
        if a.default not in (None, False, [], ()) and not isinstance(a, argparse._CountAction):
            formatted = sp._get_formatter()._get_help_string(a) % {"default": a.default, "prog": sp.prog}
            assert "default" in formatted.lower(), (name, a.option_strings, a.help)
    assert "-v, --verbose" in text and "-q, --quiet" in text, name


def test_sim_vehicle_options_have_help_and_version(capsys):
    p = sim_cli.build_parser()
    for a in _options(p):
        assert a.help, a.option_strings
    text = " ".join(p.format_help().split())
    assert "step (Hz) (default: 250.0)" in text                       # defaults shown, as on quadlink's commands
    with pytest.raises(SystemExit) as e:
        p.parse_args(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip().startswith(f"sim-vehicle {quadlink.__version__}")
    args = p.parse_args(["-q", "-vv"])
    assert args.quiet and args.verbose == 2


def test_version_is_the_installed_distribution_version(capsys):
    from importlib.metadata import version
    assert quadlink.__version__ == version("quadlink")
    with pytest.raises(SystemExit):
        cli_main(["--version"])
    assert capsys.readouterr().out.split()[:2] == ["quadlink", quadlink.__version__]


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "--durtion", "3"], "quadlink simulate: unrecognized arguments: --durtion 3"),
    (["montecarlo", "--runs"], "quadlink montecarlo: argument --runs: expected one argument"),
    (["fly", "--output", "torque"], "quadlink fly: argument --output: invalid choice: 'torque'"),
    (["simulat"], "did you mean 'simulate'?"),
])
def test_argument_errors_are_one_line_naming_the_subcommand(argv, needle, capsys):
    with pytest.raises(SystemExit) as e:
        cli_main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


def test_verbosity_sets_the_library_loggers():
    s = io.StringIO()
    for kw, level in (({}, logging.INFO), ({"quiet": True}, logging.WARNING), ({"verbose": 1}, logging.DEBUG)):
        setup_logging(stream=s, **kw)
        for name in ("quadlink", "sim_vehicle"):
            log = logging.getLogger(name)
            assert log.level == level
            assert sum(getattr(h, "_quadlink_cli", False) for h in log.handlers) == 1   # replaced, not stacked
    logging.getLogger("quadlink.offboard").info("[fly] hello")
    assert "[fly] hello" in s.getvalue()                 # -v: DEBUG level and a name prefix
    setup_logging()


def test_progress_reports_at_least_once_a_second_without_updates():
    s = io.StringIO()
    bar = Progress(4, "montecarlo", stream=s, every_s=0.1)
    t0 = time.monotonic()
    while s.getvalue().count("\n") < 3 and time.monotonic() - t0 < 30:
        time.sleep(0.02)
    lines = s.getvalue().splitlines()
    assert len(lines) >= 3 and all("0/4 runs" in ln and "elapsed" in ln for ln in lines[:3]), lines
    bar.update(4)
    n = len(s.getvalue().splitlines())
    assert "4/4 runs 100.0%" in s.getvalue().splitlines()[-1]
    time.sleep(0.35)
    assert len(s.getvalue().splitlines()) == n            # done: the ticker stopped
