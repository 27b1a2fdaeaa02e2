# Two entry points on a fresh machine: `make demo` and `make test`. Each creates .venv itself.
#   make demo    installs quadlink alone (numpy, matplotlib, pymavlink) and flies the paper's step
#   make test    adds the test tools (the `test` extra: pytest, xdist, MAVSDK, dask, ruff, mypy, build; MAVProxy)
#                and runs the whole suite on 4 workers (WORKERS=N to change)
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
# pytest-xdist workers for `make test`: 4 on the 2-core machine. The process tests wait more than they compute
# (real-time flights, failsafe timeouts, start-ups: summed over the suite their wall time is several times their
# CPU time), so 2 workers left the cores idle; every port is picked free, so tests may run side by side.
# `make check` (CPU-bound unit tests) keeps 2. --dist loadgroup: tests sharing an expensive module fixture run on
# one worker (tests/conftest.py SHARED_FIXTURE_GROUPS). docs/testing.md has the measurements.
WORKERS ?= 4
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

$(TEST): $(BASE)
	$(BIN)/python -m pip install -q --no-compile -e '.[test]'
	$(BIN)/python -m pip install -q --no-compile --no-deps $(MAVPROXY)
	rm -f $(VENV)/.installed-test-*; touch $(TEST)

demo: $(BASE)
	$(BIN)/quadlink demo --out out/demo

test: $(TEST)
	$(BIN)/python -m pytest -q -n $(WORKERS) --dist loadgroup -m "not realtime" $(PYTEST_ARGS)
	$(BIN)/python -m pytest -q -m realtime $(PYTEST_ARGS)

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
