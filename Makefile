# Two commands: `make demo` (set up + run the main job) and `make test` (set up + run the tests).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-all bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# --no-compile: pip's byte-compiling of every installed module (jax, scipy, sympy, matplotlib...) was half the
# install on a fresh machine (measured: 90 s -> 44 s); Python compiles the modules it imports on first use.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --no-compile -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/jaxthrow demo

# The suite spends most of its time compiling, one test at a time per process: one worker per core
# (pytest-xdist), at most 4 (each holds its compiled functions in memory); a module's tests on one worker
# (--dist loadfile), so that its fixtures (a pipeline run on the real pitches, say) are computed once.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --maxprocesses 4 --dist loadfile

# The same, and the slow studies that CI leaves out (`@pytest.mark.slow`: more random trees against Pinocchio,
# the longer gradient and re-simulation studies).
test-all: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --maxprocesses 4 --dist loadfile -m "slow or not slow"

bench: $(STAMP)
	$(BIN)/python benchmarks/dynamics.py

clean:
	rm -rf $(VENV) out .pytest_cache
