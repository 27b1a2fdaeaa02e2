# Two entry points on a fresh machine: `make demo` and `make test`. Each creates .venv itself.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(shell cat pyproject.toml | sha1sum | cut -c1-12)

.PHONY: demo test bench soak clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	rm -f $(VENV)/.installed-*; touch $(STAMP)

demo: $(STAMP)
	$(BIN)/quadlink demo --out out/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

# The quick benchmarks (a few minutes). The long ones run on their own: `make soak` (30 min real-time hover),
# `$(BIN)/python bench/fuzz_full.py` (100,000 datagrams per endpoint), `$(BIN)/python bench/impair_grid.py`.
bench: $(STAMP)
	for b in offline batch vehicle loopback; do echo "== bench/$$b.py"; $(BIN)/python bench/$$b.py || exit 1; done

soak: $(STAMP)
	$(BIN)/python bench/soak.py --minutes 30

clean:
	rm -rf $(VENV) out .pytest_cache
