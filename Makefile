# gransuspension: the two commands a new user needs are `make demo` and `make test`.
# Each builds the virtual environment .venv from nothing when it is missing.

SHELL := /bin/bash
# python3.12 (or newer): the first interpreter that actually runs (a pyenv shim may exist but fail).
PYTHON ?= $(shell for p in python3.12 python3.13 $${PYENV_ROOT:-$$HOME/.pyenv}/versions/3.12*/bin/python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do \
             if command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then echo $$p; break; fi; done)
VENV := .venv
PY := $(VENV)/bin/python
MIGFLOW_VENV := .venv-migflow
# One thread per process: timings and results do not depend on BLAS threading.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
export PYTHONUNBUFFERED := 1

.PHONY: all demo test test-mpi bench results venv migflow-venv clean

all: test

$(VENV)/.installed: pyproject.toml
	@test -n "$(PYTHON)" || { echo "error: no Python >= 3.12 found (set PYTHON=/path/to/python3.12)"; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,solver]"
	touch $@

venv: $(VENV)/.installed

demo: $(VENV)/.installed
	$(PY) demos/channel_drag.py

test: $(VENV)/.installed
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q tests

# The MPI scripts of tests/mpi on 2 ranks (the tests also compare them with one rank and 3).
MPIRUN := $(VENV)/bin/mpirun
MPI_OUT := output/test-mpi
test-mpi: $(VENV)/.installed
	rm -rf $(MPI_OUT) && mkdir -p $(MPI_OUT)
	$(MPIRUN) -n 2 $(PY) tests/mpi/fluid_parallel.py $(MPI_OUT)/fluid.json iterative
	$(MPIRUN) -n 2 $(PY) tests/mpi/coupled_parallel.py $(MPI_OUT)/coupled.json
	$(MPIRUN) -n 2 $(PY) tests/mpi/restart_parallel.py $(MPI_OUT)/restart.json $(MPI_OUT)/checkpoints
	$(MPIRUN) -n 2 $(PY) tests/mpi/grains_parallel.py pile $(MPI_OUT)/grains_pile.json
	$(MPIRUN) -n 2 $(PY) tests/mpi/grains_parallel.py checkpoint $(MPI_OUT)/grains_checkpoint.json $(MPI_OUT)/grain_checkpoints
	$(PY) -c 'import json, sys; [print(f, {k: f"{len(v)} values" if isinstance(v, list) else v for k, v in json.load(open(f)).items()}) for f in sys.argv[1:]]' \
		$(MPI_OUT)/fluid.json $(MPI_OUT)/coupled.json $(MPI_OUT)/restart.json $(MPI_OUT)/grains_pile.json

# Timings against MigFlow, written to benchmarks/results/*.json (a few hours here).
# flow.py (the flowing 3D channel, each contact solver) and silo.py (a discharging
# silo in both codes) are the grain solver's claims; rest.py the resting overlaps;
# immersed_ranks.py a pile in a fluid on 1 and 2 ranks.
bench: $(VENV)/.installed $(MIGFLOW_VENV)/.installed
	$(PY) benchmarks/flow.py --sizes 6.6k,25k
	$(PY) benchmarks/silo.py
	$(PY) benchmarks/rest.py
	$(PY) benchmarks/grains.py
	$(PY) benchmarks/fluid.py
	$(PY) benchmarks/accuracy.py
	$(PY) benchmarks/coupled.py
	$(PY) benchmarks/immersed_ranks.py

# The tables of docs/results.md rebuilt from the sweep rows in docs/data/.
results: $(VENV)/.installed
	$(PY) docs/make_results.py

# The peer code (MigFlow, GPL) lives in its own venv, only to be run side by side.
# mkl<2026: MigFlow's Pardiso solver needs MKL 2025's libmkl_rt.so.2; without it
# MigFlow silently falls back to a 30x slower SciPy solver.
$(MIGFLOW_VENV)/.installed:
	@test -n "$(PYTHON)" || { echo "error: no Python >= 3.12 found"; exit 1; }
	test -x $(MIGFLOW_VENV)/bin/python || $(PYTHON) -m venv $(MIGFLOW_VENV)
	$(MIGFLOW_VENV)/bin/python -m pip install -q migflow gmsh scipy "mkl<2026"
	touch $@

migflow-venv: $(MIGFLOW_VENV)/.installed

clean:
	rm -rf $(VENV) $(MIGFLOW_VENV) output build *.egg-info
