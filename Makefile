# Two entry points, each sets itself up on a fresh clone:
#   make demo   - Do Nothing, Back-stepping, APF and the learned filter on one seeded 40-bottle
#                 task: a table, demo.png, and demo.mp4 (Do Nothing beside the filter)
#   make test   - run the whole test suite
#
# TORCH_SPEC picks the torch wheel installed before the package. The default pin is a CPU
# build on the project's machines; elsewhere override it, e.g. `make test TORCH_SPEC=torch`.
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin

.PHONY: demo test setup clean bench

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/pip install --quiet -e ".[dev,ray]"
	touch $@

setup: $(BIN)/.installed

demo: setup
	$(BIN)/dcbf demo --objects 40 --seed 3 --out demo.png --video demo.mp4

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/python benchmarks/sim_throughput.py

clean:
	rm -rf $(VENV)
