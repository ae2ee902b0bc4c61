# Quick start: `make demo` then `make test`. Both create .venv and install on first use.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean system-deps

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

# Open3D's wheel needs libusb at import time; Debian/Ubuntu do not ship it by default.
system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) >/dev/null; \
	  else echo "Open3D needs libusb-1.0: install it (e.g. sudo apt-get install libusb-1.0-0)"; fi; \
	fi

demo: $(STAMP)
	@mkdir -p out/demo
	$(BIN)/sponge plan --dish bowl --model default --planner ilp --confidence 0.9 --out out/demo --json > out/demo/summary.json
	@cat out/demo/summary.json
	$(BIN)/sponge execute --plan out/demo/plan.json --retries 2 --json --png out/demo/executed.png > out/demo/executed.json
	@$(BIN)/python -c "import json; r = json.load(open('out/demo/executed.json')); print('executed in the physics: coverage', r['coverage'], 'with', r['waypoints'], 'presses,', r['failed_presses'], 'failed,', r['retried_presses'], 'pressed again turned')"
	@echo "wrote out/demo/plan.json (waypoints), plan.png (picture), plan.html (3D view), summary.json and executed.json (reports), executed.png"

# The tests run side by side, one per core (pytest-xdist); TEST_WORKERS=0 runs them in one process.
TEST_WORKERS ?= auto
test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist worksteal

bench: $(STAMP)
	$(BIN)/python benchmarks/press.py

clean:
	rm -rf $(VENV) out build src/*.egg-info
