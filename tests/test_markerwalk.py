"""The unit/process guess of tests/markerwalk.py on small sources: what a test reaches decides its marker."""
from __future__ import annotations

import itertools
import textwrap

import markerwalk

_n = itertools.count()


def _reaches(tmp_path, body: str, start: str = "test_it") -> bool:
    f = tmp_path / f"test_probe_{next(_n)}.py"          # a new path each time: the walk caches per file
    f.write_text(textwrap.dedent(body))
    return markerwalk._reaches_processes(f, [start])


def test_an_import_inside_the_test_body_is_followed(tmp_path):
    # the RotorPy turn of test_yaw_authority imported flightmatrix in its body and was guessed `unit`
    assert _reaches(tmp_path, """
        def test_it(tmp_path):
            from testkit import flightmatrix as fm
            fm.run_case(None, tmp_path)
        """)


def test_a_pure_helper_of_the_same_module_stays_unit(tmp_path):
    assert not _reaches(tmp_path, """
        def test_it():
            from testkit import flightmatrix as fm
            fm.Case("px4", "rates", "3,-2,-4")
        """)


def test_a_module_level_import_and_a_direct_process_name(tmp_path):
    assert _reaches(tmp_path, """
        from testkit import flightmatrix as fm
        def test_it(tmp_path):
            fm.run_case(None, tmp_path)
        """)
    assert _reaches(tmp_path, """
        import subprocess
        def test_it():
            subprocess.run(["true"])
        """)
    assert not _reaches(tmp_path, """
        import math
        def test_it():
            assert math.isfinite(1.0)
        """)
