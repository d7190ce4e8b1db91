# One set-up path for people and CI: every target creates .venv if it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# One BLAS/OpenMP thread per solve: IPOPT/MUMPS on 2 cores runs slower with more
# (reference/planner-notes.md: 2.3x slower with default threads and a second job).
export OMP_NUM_THREADS ?= 1
export MAVLINK20 := 1

.PHONY: demo test lint bench clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,mavproxy]'
	$(BIN)/python -m pip install --quiet --no-deps 'mavproxy>=1.8'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/mintraj demo

lint: $(STAMP)
	$(BIN)/ruff check planner gcs sitl logs mavio mintraj tests bench
	$(BIN)/mypy

# One process by default. TEST_WORKERS=2 runs two pytest-xdist workers, the compute-only
# tests (planner solves) on one and the real-time flights on the other (tests/conftest.py):
# 11-12.5 min instead of about 22 on the 2-core host of 2026-12-16, but a flight beside a
# solve misses wall-clock limits when the host is slow: of six clean-clone runs, three
# passed, two failed one real-time test each (both mended) and one, on a host stealing CPU
# (14:55 of pytest), five.
TEST_WORKERS ?= 0
test: lint
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup --durations=15 tests

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/python -m bench.run

clean:
	rm -rf $(VENV) .mypy_cache .pytest_cache .ruff_cache
