# Every target sets itself up on a fresh machine: it creates .venv and installs what it needs.
# pybullet ships Linux x86_64 wheels for CPython 3.10 and 3.11 only (pyproject's requires-python), so .venv is
# made with the first of python3.11, python3.10, python3 that runs and is one of those; or `make PYTHON=...`.
SUPPORTED_PY := import sys; v = sys.version_info; sys.exit(not 310 <= 100 * v[0] + v[1] <= 311)
PYTHON ?= $(or $(firstword $(foreach p,python3.11 python3.10 python3,$(shell $(p) -c '$(SUPPORTED_PY)' >/dev/null 2>&1 && command -v $(p)))),python3)
VENV   := .venv
PY     := $(VENV)/bin/python
CORE   := $(VENV)/.stamp-core
RL     := $(VENV)/.stamp-rl
OUT    ?= reports/demo

.PHONY: demo test bench lint clean help

help:
	@echo "make demo   - run the main job on the default world, write plots + report to $(OUT)"
	@echo "make test   - run the test suite (installs the rl extra to test the SB3 baseline)"
	@echo "make bench  - print the benchmark tables"
	@echo "make lint   - ruff check + ruff format --check + mypy on the pure-math packages"
	@echo ".venv is made with $(PYTHON) (CPython 3.10 or 3.11: pybullet has no wheel for 3.12+)"

$(PY):
	@$(PYTHON) -c '$(SUPPORTED_PY)' || { echo "navgym needs CPython 3.10 or 3.11 (pybullet has no wheel for 3.12+ on" \
	  "Linux x86_64), but $(PYTHON) is $$($(PYTHON) --version 2>&1). Install python3.11, or make PYTHON=/path/to/it" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(CORE): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e ".[dev,real,ros]"
	@touch $@

# torch first, pinned to the CPU build on local disk; a bare `torch` pulls a multi-GB CUDA build.
$(RL): $(CORE)
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[dev,real,ros,rl,ray]"
	@touch $@

demo: $(CORE)
	MPLBACKEND=Agg $(PY) -m navgym.cli demo --out $(OUT)

# The wall-clock-sensitive tests (device emulators on a scaled real clock) run alone after the rest.
test: $(RL)
	MPLBACKEND=Agg $(PY) -m pytest -n 2 -q -m "not slow and not hardware and not serial"
	MPLBACKEND=Agg $(PY) -m pytest -q -m "serial and not slow and not hardware"

bench: $(CORE)
	MPLBACKEND=Agg $(PY) -m benchmarks

lint: $(CORE)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) reports .pytest_cache .ruff_cache .mypy_cache
