"""`quadlink simulate`: the metrics.json schema, the three figures, Table I on stdout, the as-printed run
reported (not hidden), and one-line errors for bad input."""
import json
import subprocess
import sys

import pytest

from conftest import REPO
from quadlink.cli import main
from quadlink.analysis.metrics import PAPER_TABLE_I

PNG = b"\x89PNG\r\n\x1a\n"
KEYS = ("rise_time_s", "overshoot_pct", "settling_time_s")


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["simulate", "--target", "10", "10", "10", "--duration", "20", "--out", str(out)])
    return rc, buf.getvalue(), out


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_writes_metrics_json_with_the_schema(paper_run):
    rc, _, out = paper_run
    assert rc == 0
    doc = json.loads((out / "metrics.json").read_text())
    for ax in "xyz":
        assert set(KEYS) <= set(doc[ax])
        for k in KEYS:
            assert isinstance(doc[ax][k], float), (ax, k)
        assert doc[ax]["overshoot_pct"] <= PAPER_TABLE_I[ax]["overshoot_pct"]
    assert doc["x"]["settling_time_s"] <= 10.0 and doc["z"]["settling_time_s"] <= 3.0
    assert doc["paper"]["y"]["overshoot_pct"] == 31.03
    assert doc["bang_bang"]["z"]["settling_time_s"] < doc["z"]["settling_time_s"]
    assert doc["diverged"] is False and doc["config"]["target_m"] == [10.0, 10.0, 10.0]


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_writes_the_three_figures(paper_run):
    _, _, out = paper_run
    for name in ("positions.png", "euler.png", "controls.png"):
        data = (out / name).read_bytes()
        assert data[:8] == PNG and len(data) > 20000, name


@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
def test_prints_table_I_three_ways(paper_run):
    _, text, _ = paper_run
    assert "paper" in text and "smc" in text and "pid" in text and "bang-bang" in text
    x = next(line for line in text.splitlines() if line.startswith("X "))
    assert "15.20" in x and "10.00" in x                      # the paper's X row is there verbatim
    assert "diverged" not in text


def test_as_printed_run_reports_the_divergence_and_writes_nulls(tmp_path, capsys):
    rc = main(["simulate", "--as-printed", "--duration", "10", "--out", str(tmp_path), "--no-plots"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "diverged at t=" in text and "AS PRINTED" in text
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["diverged"] is True
    assert all(doc[ax][k] is None for ax in "xyz" for k in KEYS)
    assert doc["notes"] and doc["notes"][0].startswith("diverged at t=")


@pytest.mark.parametrize("argv,needle", [
    (["--target", "1", "two", "3"], "'two'"),
    (["--duration", "-5"], "'-5'"),
    (["--duration", "nan"], "'nan'"),
    (["--switch", "signum"], "'signum'"),
    (["--as-printed", "roll"], "'roll'"),
    (["--reference", "ramp"], "'ramp'"),
    (["--rate-hz", "300"], "'1000'"),                       # physics 1000 Hz not a multiple of 300
    (["--mixer", "fancy"], "'fancy'"),
    (["--target", "1", "2"], "--target"),
])
def test_bad_arguments_give_one_line_naming_the_value(tmp_path, capsys, argv, needle):
    try:
        rc = main(["simulate", "--out", str(tmp_path), "--no-plots", "--duration", "0.1"] + argv)
    except SystemExit as e:            # argparse-level errors exit from the parser
        rc = e.code
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "metrics.json").exists()


def test_bad_airframe_file_is_rejected_naming_the_field(tmp_path, capsys):
    text = (REPO / "quadlink" / "airframes" / "os4.toml").read_text().replace("mass_kg = 0.65", "mass_kg = -0.65")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    rc = main(["simulate", "--airframe", str(bad), "--out", str(tmp_path), "--no-plots"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "mass_kg" in err and "bad.toml" in err


def test_console_script_runs_as_a_process(tmp_path):
    """The real entry point (python -m quadlink), exit code and files, for a short run. --no-plots: the figures
    are checked on the in-process run above (test_writes_the_three_figures); drawing them again here cost ~1.3 s
    of CPU (matplotlib's import and three figures)."""
    p = subprocess.run([sys.executable, "-m", "quadlink", "simulate", "--target", "1", "-1", "2",
                        "--duration", "4", "--switch", "sat", "--out", str(tmp_path), "--no-plots"],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["config"]["switch"] == "sat" and doc["y"]["settling_time_s"] is not None
    assert not (tmp_path / "controls.png").exists()          # --no-plots honoured
