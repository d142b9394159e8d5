# The two commands (README): `make demo` runs the default pipeline, `make test` runs the tests.
# Both set everything up first: a virtual environment in .venv with the pinned packages (and,
# with apt-get, Mesa's software Vulkan for the headless Rerun screenshots).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test setup schemas bench clean-runs

$(STAMP): pyproject.toml requirements.lock
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), "imuflow needs Python 3.11, found " + sys.version.split()[0]'
	@$(PYTHON) -m venv --help >/dev/null 2>&1 && $(PYTHON) -c 'import ensurepip' 2>/dev/null || \
	  { echo "python3-venv is missing; installing it with apt-get"; apt-get update -qq && apt-get install -y -qq python3-venv; }
	@dpkg -s mesa-vulkan-drivers >/dev/null 2>&1 || ! command -v apt-get >/dev/null || \
	  { echo "Mesa's software Vulkan is missing (the headless Rerun screenshots need it); installing it with apt-get"; \
	    apt-get update -qq && apt-get install -y -qq mesa-vulkan-drivers; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -c requirements.lock -e '.[test]'
	$(BIN)/python -m imuflow.cli.warmup   # numba's kernels compiled into their cache once, here
	@touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/imuflow run pipeline.yaml

# four pytest workers (pytest-xdist), a test file to a worker, the longest files first
# (tests/conftest.py): most tests wait on processes they pace in real time (two workers
# kept 0.85 of the 2 cores busy on average), so four files at a time; TEST_WORKERS=0: one.
# --no-loadscope-reorder: xdist hands out files in the collection's order (longest first)
# instead of by their number of tests, which sent the long files of few tests out last.
# PYTHONDONTWRITEBYTECODE emptied: byte code is written to __pycache__ (ignored by git), as
# Python does by default; where the environment turns that off, each of the suite's ~600
# Python processes compiled imuflow's sources again (0.45 CPU s for `imuflow check`) and
# each worker rewrote every test module's asserts (11 CPU s a worker)
TEST_WORKERS ?= 4
test: $(STAMP)
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -q $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder)

schemas: $(STAMP)
	$(BIN)/python -m grpc_tools.protoc -I schemas --python_out=. --pyi_out=. schemas/imuflow/v1/*.proto

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean-runs:
	rm -rf recordings/runs
