# One set-up path for people and CI: every target creates .venv if it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# One BLAS/OpenMP thread per solve: IPOPT/MUMPS on 2 cores runs slower with more
# (2.3x slower with default threads beside a second job; docs/testing.md).
export OMP_NUM_THREADS ?= 1
export MAVLINK20 := 1

.PHONY: demo test test-fast lint bench clean venv stored-plans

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
	$(BIN)/ruff check planner gcs sitl logs mavio mintraj campaign tests bench scripts
	$(BIN)/mypy

# Three runs of pytest. First, side by side: the offline tests (solves, encoders, logs:
# the modules marked offline) on $(TEST_WORKERS) xdist workers under SCHED_IDLE, one file
# per worker at a time, and the real-time tests (flights, streams, probes: paced against
# the wall clock) in one process at normal priority, so that a solve only gets the CPU a
# flight leaves. Then, alone, the real-time tests that fly the stored paper-2 plan (the
# end-to-end flight tests: several processes each, MAVSDK's among them); beside the
# solves, even idle ones, they fell behind real time (tests/conftest.py, tests/e2e). The
# offline run's report is printed when it ends. Any run failing (or collecting nothing:
# exit 5) fails the target; all three always run. The flights fly the stored paper-2
# plan (tests/data/paper2-12x5.json; `make stored-plans` remakes it). A real-time test
# that fails while the host itself stalled runs again, at most twice (tests/hostwatch.py).
TEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest --durations=10
test: lint
	@shared=$$(mktemp -d); \
	( MINTRAJ_TEST_SCHED=idle $(PYTEST) -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder \
	    -m 'not realtime' tests > $$shared/offline.log 2>&1; echo $$? > $$shared/offline.rc ) & \
	$(PYTEST) -p no:xdist -m 'realtime and not plan_flight' tests; \
	realtime=$$?; \
	wait; \
	echo "==================== the offline tests (SCHED_IDLE, $(TEST_WORKERS) workers) ===================="; \
	cat $$shared/offline.log; \
	offline=$$(cat $$shared/offline.rc); \
	echo "==================== the flights of the stored plan, alone ===================="; \
	$(PYTEST) -p no:xdist -m plan_flight tests; \
	flights=$$?; \
	rm -rf $$shared; \
	echo "make test: real-time tests exit $$realtime, offline tests exit $$offline, plan flights exit $$flights"; \
	test "$$offline" -eq 0 && test "$$realtime" -eq 0 && test "$$flights" -eq 0

# The developers' loop: lint and the offline tests but the slowest modules (marked
# slow), on $(TEST_WORKERS) workers; a few minutes.
test-fast: lint
	$(PYTEST) -n $(TEST_WORKERS) -m 'not realtime and not slow' tests

# The plans the flight tests fly (paper-2, gates-4, survey-point; PLANS="gates-4" for one),
# remade by the real `mintraj plan` of this checkout (minutes each); the script records
# the command and the commit beside each.
stored-plans: $(STAMP)
	$(BIN)/python scripts/regen_stored_plans.py $(PLANS)

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/python -m bench.run

clean:
	rm -rf $(VENV) .mypy_cache .pytest_cache .ruff_cache
