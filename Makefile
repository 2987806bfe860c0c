# The two commands: `make reproduce` (the paper's Section 5) and `make test` (the suite).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: reproduce test check unit bench lint docs clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

reproduce: $(STAMP)
	$(BIN)/endoik reproduce --out out

# The whole suite (what CI runs): lint, types, the import contract (pyproject.toml), every test. The tests run on every core
# (pytest-xdist): most of their time is Numba compiling each test model's kernels, one
# core per process; the workers share the kernel cache.
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m pytest -q -n auto --dist worksteal

# The fast check while working: lint, types, the import contract and the tests not marked slow
# (under a minute).
check: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m pytest -q -m "not slow" -x -n auto --dist worksteal

# The unit tier: tests/unit, which compiles and runs no kernel (seconds).
unit: $(STAMP)
	$(BIN)/python -m pytest -q tests/unit -m "not slow" -x

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e ".[test,bench]"
	$(BIN)/python benchmarks/bench.py --out bench-out
	$(BIN)/python benchmarks/bench_robots.py --out bench-out

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples

clean:
	rm -rf $(VENV) out bench-out

# Regenerate the checked-in reproduction page and its figures.
docs: $(STAMP)
	$(BIN)/endoik reproduce --out out
	cp out/fig*.png docs/figures/
	{ head -n 1 out/report.md; echo; \
	  echo 'This page is the output of the reproduction, checked in: `report.md` of `make docs` (that is, `make reproduce` plus this copy) with the figures copied to `docs/figures/`. The machine-readable rows are in `report.json` of the same run. The proofs of the tighter radii are in [convergence.md](convergence.md).'; \
	  tail -n +2 out/report.md; } | sed 's/](fig\([0-9]\)/](figures\/fig\1/' > docs/reproduction.md
