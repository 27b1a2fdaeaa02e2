"""testkit/vfreeze.py's freeze spec: one freeze S@T, or several in the same step S@T+S2@T2 (a second freeze inside a
recovery is what the recovery's own setpoints must survive; FreezeGovernor.recover lifts some held-rate bounds while a
resumed climb brakes, docs/flying-real-vehicles.md "Session 20 (lead)")."""
from __future__ import annotations

import pytest

from testkit import flightmatrix as fm
from testkit.vfreeze import parse, parse_all

pytestmark = pytest.mark.unit


def test_one_freeze_and_two_in_time_order():
    assert parse("0.6@1.25") == (0.6, 1.25)
    assert parse_all("0.6@1.25") == [(0.6, 1.25)]
    assert parse_all("0.3@2.5+0.6@1.0") == [(0.6, 1.0), (0.3, 2.5)]
    assert parse_all("0.6@1.0+0.6@1.6") == [(0.6, 1.0), (0.6, 1.6)]        # back to back is allowed ...
    assert len(parse_all("0.6@0.9598+0.6@1.5596")) == 2                     # ... as the matrix rounds it (0.1 ms)


@pytest.mark.parametrize("spec, word", [("0.6@1.0+0.6@1.5", "before the one"), ("0.6", "expected S@T"),
                                        ("0@1", "0 < S < 60"), ("0.6@-1", "0 <= T"), ("0.6@1+x@2", "expected S@T")])
def test_a_bad_spec_is_refused_with_the_reason(spec, word):
    with pytest.raises(ValueError, match=word):
        parse_all(spec)


def test_the_matrix_turns_each_fraction_into_its_own_delay(monkeypatch, tmp_path):
    """vfreeze:S@F+S2@F2: each F x the offline settling of the step, joined for testkit.vfreeze."""
    monkeypatch.setattr(fm, "_freeze_delay_s", lambda case, frac: 4.0 * float(frac))
    seen = {}

    def fake_start(argv, **kw):
        seen.setdefault("argv", argv)
        raise RuntimeError("stop here")

    monkeypatch.setattr(fm, "_start", fake_start)
    monkeypatch.setattr(fm, "_free_port", lambda: 14550)    # a unit test opens no socket (nothing is started)
    case = fm.Case("px4", "rates", "3,-2,-4", "vfreeze:0.6@0.25+0.3@0.5")
    with pytest.raises(RuntimeError, match="stop here"):
        fm.run_case(case, tmp_path)
    argv = seen["argv"]
    i = argv.index("testkit.vfreeze")
    assert argv[i + 2:i + 4] == ["0.6@1.0000+0.3@2.0000", "fly"]
