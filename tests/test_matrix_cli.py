"""bench/matrix.py's command line: a first step that begins with "-" is read without the "=" trick, bad steps are a
clear argparse error (exit 2) before anything flies."""
from __future__ import annotations


import pytest

from benchload import load_bench



def _matrix():
    return load_bench("matrix")


def test_first_step_with_a_minus_parses_without_equals():
    m = _matrix()
    a = m.parse_args(["--steps", "-0.52,0.11,-0.78;3,-2,-4@90", "--conditions", "nominal", "--jobs", "1"])
    assert a.steps == "-0.52,0.11,-0.78;3,-2,-4@90"
    assert a.conditions == "nominal" and a.jobs == 1
    assert m.parse_args(["--steps", "-.5,0,-1"]).steps == "-.5,0,-1"
    assert m.parse_args(["--steps=-1,0,-1"]).steps == "-1,0,-1"           # the old spelling still works
    assert m.parse_args(["--steps", "2,0,-2@-90"]).steps == "2,0,-2@-90"


def test_joined_only_for_value_options_and_dash_digit_values():
    m = _matrix()
    assert m.join_dash_values(["--steps", "-1,0,-1"]) == ["--steps=-1,0,-1"]
    # a following option stays an option (argparse then says the value is missing), and the extra-argument options
    # keep their own values untouched
    assert m.join_dash_values(["--steps", "--jobs", "2"]) == ["--steps", "--jobs", "2"]
    assert m.join_dash_values(["--vehicle-arg", "--airframe"]) == ["--vehicle-arg", "--airframe"]
    assert m.join_dash_values(["--steps"]) == ["--steps"]


@pytest.mark.parametrize("argv", [["--steps"], ["--steps", "--jobs", "1"], ["--steps", "-1,0"], ["--steps", "1,2,x"],
                                  ["--steps", "-1,0,-1@yaw"], ["--steps", "nan,0,-1"], ["--steps", "1,0,-1;inf,0,-1"]])
def test_bad_steps_are_a_clear_error(argv, capsys):
    m = _matrix()
    with pytest.raises(SystemExit) as e:
        m.parse_args(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--steps" in err and "Traceback" not in err


def test_slow_link_conditions():
    from testkit import flightmatrix as fm
    assert fm.slow_link("slow") == (50.0, 20.0)
    assert fm.slow_link("slow:30") == (30.0, 20.0)
    assert fm.slow_link("slow:100+5") == (100.0, 5.0)
    assert fm.slow_link("nominal") is None and fm.slow_link("stall:0.3@0.5") is None
    for bad in ("slow:", "slow:x", "slow:0", "slow:30+-1", "slow:nan", "slow:30+inf"):
        with pytest.raises(ValueError, match="slow"):
            fm.slow_link(bad)


def test_bad_slow_condition_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as e:
        _matrix().parse_args(["--conditions", "nominal,slow:fast"])
    assert e.value.code == 2 and "--conditions" in capsys.readouterr().err
