# Two entry points, each sets itself up on a fresh clone:
#   make demo   - Do Nothing, Back-stepping, APF and the learned filter on one seeded 40-bottle
#                 task: a table, demo.png, and demo.mp4 (Do Nothing beside the filter)
#   make test   - run the whole test suite
#
# Set-up installs the exact versions the shipped results were made with: TORCH_SPEC pins torch
# (a CPU build on the project's machines; elsewhere override it, e.g. `make test TORCH_SPEC=torch`)
# and constraints.txt everything else, MuJoCo and NumPy included (README: Versions).
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
CONSTRAINTS ?= constraints.txt
TEST_WORKERS ?= 3  # pytest-xdist workers: 3 keep two cores busy while some tests wait on subprocesses
BIN := $(VENV)/bin

.PHONY: demo test setup native clean bench lock

$(BIN)/.installed: pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/pip install --quiet -c $(CONSTRAINTS) -e ".[dev,ray,viewer,onnx,household,household-test]"
	touch $@

setup: $(BIN)/.installed native

# The C++ library of the native backend (native/, `Deployment(backend="native")`), built where cmake
# and a C++ compiler are present; without them, or if the build fails, set-up goes on without it.
NATIVE_BUILD ?= native/build
native:
	@if command -v cmake >/dev/null 2>&1 && command -v $${CXX:-c++} >/dev/null 2>&1; then \
	  if cmake -S native -B $(NATIVE_BUILD) -DCMAKE_BUILD_TYPE=Release >$(NATIVE_BUILD).log 2>&1 && cmake --build $(NATIVE_BUILD) -j2 >>$(NATIVE_BUILD).log 2>&1; then \
	    echo "native: built $(NATIVE_BUILD)/libdcbf_native.so"; \
	  else echo "native: the build failed (see $(NATIVE_BUILD).log); the native backend is not available, the others are"; fi; \
	else echo "native: no cmake or C++ compiler ($${CXX:-c++}); the native backend is not available, the others are"; fi

demo: setup
	$(BIN)/dcbf demo --objects 40 --seed 3 --out demo.png --video demo.mp4

test: setup
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

bench: setup
	$(BIN)/python benchmarks/throughput.py sim

# After an upgrade on purpose: write what is installed as the new constraints (then rerun the
# benchmark and the cards' measurements, whose recorded versions the tests compare with).
lock: setup
	{ sed -n '1,/^$$/p' $(CONSTRAINTS) | grep '^#'; $(BIN)/pip freeze --exclude-editable | grep -v '^torch=='; } > $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)

clean:
	rm -rf $(VENV)
