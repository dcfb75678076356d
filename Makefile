# Every target calls the heapfoam CLI; the logic lives in the package.
SCENE ?= square-15hz
VENV := .venv
HEAPFOAM := $(VENV)/bin/heapfoam
STAMP := $(VENV)/.installed

.PHONY: setup demo heap test lint bench

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh

demo: setup
	$(HEAPFOAM) show $(SCENE)
	$(HEAPFOAM) heap $(SCENE) --pressure theory

heap: setup
	$(HEAPFOAM) heap $(SCENE) --pressure theory

lint: setup
	$(VENV)/bin/ruff check pipeline tests
	$(VENV)/bin/ruff format --check pipeline tests

test: lint
	$(VENV)/bin/python -m pytest -q

bench: setup
	$(HEAPFOAM) bench
