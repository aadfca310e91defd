# Two commands on a fresh machine: `make demo` and `make test`. Each sets up .venv itself.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
# torch first, pinned to the CPU wheel on this machine's disk: any other torch request downloads gigabytes.
TORCH := torch==2.13.0

.PHONY: install demo reproduce test test-fast test-boundscheck test-min lint docs tables calibrate clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip "setuptools>=77"
	$(BIN)/python -m pip install --quiet $(TORCH)
	$(BIN)/python -m pip install --quiet -e ".[plot,train,dev,ray,docs]"
	touch $(STAMP)

install: $(STAMP)

demo: install  ## train a short PPO on Maglev5DOF-v0 and compare it with the passive vehicle and LQR (~3 min)
	$(BIN)/maglev train --config configs/ppo/maglev5dof-demo.yaml --out runs --overwrite
	$(BIN)/maglev compare --config configs/compare/maglev5dof-demo.yaml --ppo-model runs/maglev5dof-demo/model.zip --out results/compare

docs: install  ## build the documentation site into site/ (mkdocs-material; warnings are errors)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

reproduce: install  ## regenerate the paper's 3-DOF and 5-DOF results into results/ and print the claims table
	$(BIN)/maglev reproduce --out results

test: install  ## the whole suite, on both cores
	$(BIN)/python -m pytest -n 2 --durations=15

test-fast: install
	$(BIN)/python -m pytest -n 2 -m "not slow"

# The compiled step's tests with every array access checked (an index outside its array is an IndexError, not
# another row's memory); compiled afresh into a cache of its own (about 2 minutes).
BOUNDSCHECK_TESTS := tests/test_stepping.py tests/test_envs.py tests/test_vector_env.py tests/test_costs.py tests/test_ramp.py tests/test_closed_loop.py
test-boundscheck: install  ## the compiled step's tests with numba's bounds checks on
	NUMBA_BOUNDSCHECK=1 NUMBA_CACHE_DIR=$(VENV)/boundscheck-cache MAGLEV_ENV_CACHE_DIR=$(VENV)/boundscheck-cache \
		$(BIN)/python -m pytest -n 2 -q $(BOUNDSCHECK_TESTS)

# The core (no extras) at the lowest versions pyproject.toml declares, in a venv of its own (a few minutes).
MIN_VENV := .venv-min
CORE_TESTS := tests/test_stepping.py tests/test_envs.py tests/test_vector_env.py tests/test_diagnostics.py \
	tests/test_forces.py tests/test_params.py tests/test_integrators.py tests/test_vehicle_3dof.py \
	tests/test_vehicle_5dof.py tests/test_costs.py tests/test_ramp.py tests/test_kernels.py \
	tests/test_numba_cache.py tests/test_layout.py
test-min:  ## the core's tests on the lowest declared numpy, scipy, gymnasium and numba
	$(PYTHON) -m venv $(MIN_VENV)
	$(MIN_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(MIN_VENV)/bin/python -m pip install --quiet $$($(PYTHON) tools/lowest_requirements.py) "pytest>=8" "pytest-xdist>=3"
	$(MIN_VENV)/bin/python -m pip install --quiet --no-deps -e .
	NUMBA_CACHE_DIR=$(MIN_VENV)/numba-cache MAGLEV_ENV_CACHE_DIR=$(MIN_VENV)/numba-cache \
		$(MIN_VENV)/bin/python -m pytest -n 2 -q $(CORE_TESTS)

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

tables: install  ## re-make maglev_env/data/image_l_corner.csv with magpylib (minutes)
	$(BIN)/python -m pip install --quiet -e ".[tables]"
	$(BIN)/python data/scripts/make_image_force_table.py

calibrate: install  ## re-fit maglev_env/data/presets/cai1995_3dof.json against the paper's 3-DOF claims
	$(BIN)/python tools/calibrate_3dof.py

clean:
	rm -rf $(VENV) $(MIN_VENV) results build dist site *.egg-info
