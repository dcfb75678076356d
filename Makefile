# Every target calls the heapfoam CLI; the logic lives in the package.
SCENE ?= square-15hz
VENV := .venv
HEAPFOAM := $(VENV)/bin/heapfoam
STAMP := $(VENV)/.installed

.PHONY: setup demo case solve extract heap compare test lint bench data reliability

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh

# Each stage is cheap to repeat: an unchanged case is not rewritten and a periodic run is not
# rerun, so a second `make demo` runs no OpenFOAM.
# ACCURACY=0.02: only the tier and mesh the measured Pareto data says that needs.
demo: setup
	$(HEAPFOAM) run $(SCENE) $(if $(ACCURACY),--accuracy $(ACCURACY))

case: setup
	$(HEAPFOAM) generate $(SCENE)

solve: case
	$(HEAPFOAM) solve $(SCENE)

extract: solve
	$(HEAPFOAM) extract $(SCENE)
	$(HEAPFOAM) extract $(SCENE) --tier potential

heap: extract
	$(HEAPFOAM) heap $(SCENE) --pressure theory
	$(HEAPFOAM) heap $(SCENE) --pressure potential
	$(HEAPFOAM) heap $(SCENE) --pressure foam

compare: heap
	$(HEAPFOAM) compare $(SCENE)

lint: setup
	$(VENV)/bin/ruff check pipeline tests
	$(VENV)/bin/ruff format --check pipeline tests

# Every test, on every core (pytest-xdist): a module's tests stay on one worker, so its
# fixtures (a solved case) are made once; the longest modules start first (tests/conftest.py).
test: lint
	$(VENV)/bin/python -m pytest -q -n auto --dist loadscope --no-loadscope-reorder

# Every study (pipeline/studies) into runs/bench/ and its block in docs/results/, then the
# tests too slow for `make test` (pytest -m slow).
bench: setup
	$(HEAPFOAM) bench --pages docs/results
	$(VENV)/bin/python -m pytest -q -m slow

# The data `--accuracy` reads in a fresh clone: the studies pareto, cfd3d and scaling, packaged.
data: setup
	$(HEAPFOAM) bench --study pareto --study cfd3d --study scaling --pages docs/results
	cp runs/bench/pareto.nc runs/bench/cfd3d.nc runs/bench/scaling.nc pipeline/data/

# docs/reliability.md: every bad input and injected fault the tests drive, as they saw it.
RELIABILITY_LOG := $(CURDIR)/runs/reliability.jsonl
PAREN := (
RELIABILITY_TESTS = $(shell grep -l "reliability$(PAREN)" tests/test_*.py)
reliability: setup
	mkdir -p runs && rm -f $(RELIABILITY_LOG)
	HEAPFOAM_RELIABILITY=$(RELIABILITY_LOG) $(VENV)/bin/python -m pytest -q \
		$(RELIABILITY_TESTS)
	$(VENV)/bin/python scripts/reliability_page.py $(RELIABILITY_LOG) docs/reliability.md
