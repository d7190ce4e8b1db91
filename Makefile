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

# Two runs of pytest side by side. The real-time tests (flights, streams, probes: they
# pace against the wall clock) in one process at normal priority; the offline ones
# (solves, encoders, logs: tests/conftest.py's OFFLINE) on $(TEST_WORKERS) xdist workers
# under SCHED_IDLE, one file per worker at a time, so that the solves take only the CPU
# the flights leave (beside a solve at the same priority, or at nice 19, a flight at
# --speed 2-3 misses wall-clock limits; tests/conftest.py has the figures). The offline
# run's report is printed after the real-time one's. Either failing (or collecting
# nothing: exit 5) fails the target. They share one paper-2 plan through
# MINTRAJ_TEST_SHARED. A real-time test that fails while the host itself stalled runs
# again, at most twice (tests/hostwatch.py).
TEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest --durations=15
test: lint
	@shared=$$(mktemp -d); \
	( MINTRAJ_TEST_SHARED=$$shared MINTRAJ_TEST_SCHED=idle $(PYTEST) -n $(TEST_WORKERS) --dist loadfile \
	    -m 'not realtime' tests > $$shared/offline.log 2>&1; echo $$? > $$shared/offline.rc ) & \
	MINTRAJ_TEST_SHARED=$$shared $(PYTEST) -p no:xdist -m realtime tests; \
	realtime=$$?; \
	wait; \
	echo "==================== the offline tests (SCHED_IDLE, $(TEST_WORKERS) workers) ===================="; \
	cat $$shared/offline.log; \
	offline=$$(cat $$shared/offline.rc); \
	rm -rf $$shared; \
	echo "make test: real-time tests exit $$realtime, offline tests exit $$offline"; \
	test "$$offline" -eq 0 && test "$$realtime" -eq 0

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/python -m bench.run

clean:
	rm -rf $(VENV) .mypy_cache .pytest_cache .ruff_cache
