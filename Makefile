# spinefem: the two commands of the README, and a few conveniences.
#   make run    create .venv if needed, then run the main job
#   make test   create .venv if needed, then the test suite serially and under mpirun -n 2
#   make lint   ruff (with McCabe complexity <= 15) and the mypy type check; both run, either fails it
VENV    := .venv
PY      := $(VENV)/bin/python
MPIRUN  := $(VENV)/bin/mpirun
STAMP   := $(VENV)/.installed
OUT     ?= results/run-$(shell date +%Y%m%d-%H%M%S)
NP      ?= 2

.PHONY: venv run test test-serial test-mpi lint ruff typecheck clean

$(STAMP): pyproject.toml
	@set -e; PYTHON=$$(scripts/find-python312); echo "creating $(VENV) with $$PYTHON"; \
	  $$PYTHON -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[wheel,test]'
	@touch $(STAMP)

venv: $(STAMP)

# The main job: intact L4-L5-S1 range of motion, six directions to 10 N*m, model vs experiment.
run: $(STAMP)
	$(MPIRUN) -n $(NP) $(VENV)/bin/spinefem rom --segment L4-S1 --stage intact --out $(OUT)

# pytest exits 5 when it collects no test: not a failure of the suite.
# PYTEST_ARGS narrows a run, e.g. make test PYTEST_ARGS=tests/test_cli.py (default: the suite).
PYTEST_ARGS ?=

test: test-serial test-mpi

test-serial: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS) || [ $$? -eq 5 ]

test-mpi: $(STAMP)
	$(MPIRUN) -n $(NP) $(PY) -m pytest -q -p no:cacheprovider $(PYTEST_ARGS) || [ $$? -eq 5 ]

LINT_PATHS := spinefem geometry forms studies tests

lint: $(STAMP)
	@rc=0; $(MAKE) --no-print-directory ruff || rc=1; \
	  $(MAKE) --no-print-directory typecheck || rc=1; exit $$rc

ruff: $(STAMP)
	$(VENV)/bin/ruff check $(LINT_PATHS)

# mypy on the installed layout (spinefem.geometry, spinefem.forms): see .ci/typecheck
typecheck: $(STAMP)
	MYPY=$(abspath $(VENV)/bin/mypy) .ci/typecheck

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
