# `make train` and `make test` create the virtual environment on first use.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test

.PHONY: train lint test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test,launchers]'
	touch $(STAMP)

# The tests also run collector=ray and the Ray launcher on a local Ray instance, and env.backend=warp
# on warp's CPU device. The Ray plugin goes in without its dependencies: it pins cloudpickle<3,
# which the joblib launcher's joblib refuses.
$(TEST_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[ray,warp]'
	$(BIN)/pip install --quiet --no-deps hydra-ray-launcher==1.2.2
	touch $(TEST_STAMP)

train: $(STAMP)  ## the main job: arch=simple at thesis scale (override with ARGS="arch=locomotion ...")
	$(BIN)/python -m footsteps.train $(ARGS)

lint: $(STAMP)  ## the lint, format and layering gate (ruff, import-linter: pyproject.toml); make test runs it first
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

# Two pytest-xdist workers: most tests wait on a child process's imports or on one MuJoCo thread,
# so two share 2 cores well (the suite 722 s -> 453 s here). PYTEST_WORKERS=auto on a larger
# machine, PYTEST_WORKERS=0 for one process.
PYTEST_WORKERS ?= 2

test: lint $(TEST_STAMP)  ## the lint gate, then the test suite (PYTEST_ARGS="-m slow" for the slow ones)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) $(PYTEST_ARGS)

bench: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py
	$(BIN)/python benchmarks/train_throughput.py
	$(BIN)/python benchmarks/collector_throughput.py

clean:
	rm -rf $(VENV)
