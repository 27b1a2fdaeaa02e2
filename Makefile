# Two entry points on a fresh machine: `make demo` and `make test`. Each creates .venv itself.
#   make demo    installs quadlink alone (numpy, matplotlib, pymavlink) and flies the paper's step
#   make test    adds the test tools (the `test` extra: pytest, xdist, MAVSDK, dask, ruff, mypy, build; MAVProxy)
#                and runs the whole suite: 6 workers (WORKERS=N to change) beside the real-time flights
#   make check   the unit tests only (no sockets, no processes): seconds
#   make lint    ruff + mypy, as CI runs them (.ci/run)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
HASH := $(shell cat pyproject.toml | sha1sum | cut -c1-12)
BASE := $(VENV)/.installed-base-$(HASH)
TEST := $(VENV)/.installed-test-$(HASH)
# --no-compile: pip would byte-compile every installed file (matplotlib, numpy, MAVProxy's GUI stack), half of the
# install's CPU; Python compiles what is imported on first use instead.
# pytest-xdist workers for `make test`: 6 on the 2-core machine. The process tests wait more than they compute
# (failsafe timeouts, start-ups, refused connections: summed over the suite their wall time is several times
# their CPU time), so 2 workers left the cores idle, 4 still ~1/3 of the time; every port is picked free, so
# tests may run side by side.
# `make check` (CPU-bound unit tests) keeps 2. --dist loadgroup: tests sharing an expensive module fixture run on
# one worker (tests/conftest.py SHARED_FIXTURE_GROUPS). docs/testing.md has the measurements.
WORKERS ?= 6
CHECK_WORKERS ?= 2
# Every test process imports pymavlink's generated dialect (a 2.4 MB module, ~0.5 s of CPU to compile) and our
# sources. pip installs with --no-compile, so that Python writes each .pyc on first import: with
# PYTHONDONTWRITEBYTECODE set in the caller's environment nothing is ever written and every one of the suite's
# several hundred processes compiles them again (measured 0.85-0.95 s of CPU per `quadlink fly` start instead of
# 0.30-0.35 s). The suite's processes write their .pyc (into .venv and the checkout, both git-ignored).
unexport PYTHONDONTWRITEBYTECODE
# tests/test_mavproxy.py's ground station, without its GUI dependencies (VTK, OpenCV: see pyproject.toml's test extra)
MAVPROXY := 'mavproxy>=1.8.75'

.PHONY: demo test check lint bench soak clean

$(BASE): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --no-compile -e .
	rm -f $(VENV)/.installed-base-*; touch $(BASE)

# The test extra includes everything the base install has: one pip run (one editable build) instead of two,
# ~9 s less on a clean clone; BASE is marked done with it.
$(TEST): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --no-compile -e '.[test]'
	$(BIN)/python -m pip install -q --no-compile --no-deps $(MAVPROXY)
	rm -f $(VENV)/.installed-test-* $(VENV)/.installed-base-*; touch $(TEST) $(BASE)

demo: $(BASE)
	$(BIN)/quadlink demo --out out/demo

# Two pytest runs side by side (tests/run_suite.py): the `realtime` flights, judged on real-time figures, one at
# a time at nice -$(PRIORITY) (their flights inherit it: quadlink/cli/procs.py), and everything else on $(WORKERS)
# workers at normal priority. The real-time flights need ~0.35 of a core and get it first; the rest takes what
# is left, so the real-time part no longer adds its ~110 s after the parallel part. Its output is printed when
# both have finished (out/realtime.log). Without the privilege to raise a priority the parallel part is
# lowered instead. REALTIME=serial runs the two parts one after the other, as before. docs/testing.md.
PRIORITY ?= 10
REALTIME ?= overlap

test: $(TEST)
	$(BIN)/python tests/run_suite.py --workers $(WORKERS) --priority $(PRIORITY) $(if $(filter serial,$(REALTIME)),--serial) -- $(PYTEST_ARGS)

check: $(TEST)
	$(BIN)/python -m pytest -q -n $(CHECK_WORKERS) --dist loadgroup -m "unit and not slow" $(PYTEST_ARGS)

lint: $(TEST)
	$(BIN)/ruff check .
	$(BIN)/mypy

# The quick benchmarks (a few minutes). The long ones run on their own: `make soak` (30 min real-time hover),
# `$(BIN)/python bench/fuzz_full.py` (100,000 datagrams per endpoint), `$(BIN)/python bench/impair_grid.py`.
bench: $(TEST)
	for b in offline batch vehicle loopback timings; do echo "== bench/$$b.py"; $(BIN)/python bench/$$b.py || exit 1; done

soak: $(BASE)
	$(BIN)/python bench/soak.py --minutes 30

clean:
	rm -rf $(VENV) out .pytest_cache
