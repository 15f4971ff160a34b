# Two commands for a new user: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv test demo bench clean

venv: $(STAMP)

# pip's notes about local index folders it skips are noise here; real errors still fail the step.
PIP    := $(VPY) -m pip install -q --disable-pip-version-check

$(STAMP): setup.py setup.cfg requirements.txt requirements-ros.txt
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	@echo "make venv: installing requirements into $(VENV)"
	@$(PIP) -r requirements.txt 2> $(VENV)/pip.log || { cat $(VENV)/pip.log; exit 1; }
	@# The ROS wheels only where rclpy is not already importable (e.g. no sourced ROS install).
	@$(VPY) -c "import rclpy" 2>/dev/null || { echo "make venv: rclpy not importable, installing the ROS 2 Jazzy wheels"; \
		$(PIP) -r requirements-ros.txt 2>> $(VENV)/pip.log || { cat $(VENV)/pip.log; exit 1; }; }
	@$(PIP) --no-deps -e . 2>> $(VENV)/pip.log || { cat $(VENV)/pip.log; exit 1; }
	@# every numba kernel the nodes use, compiled once into numba's cache (not once per node process)
	@echo "make venv: compiling the numba kernels (fivesix warm-up)"
	@$(VENV)/bin/fivesix warm-up
	@touch $(STAMP)

test: venv
	$(VPY) -m pytest -q test

demo: venv
	$(VENV)/bin/fivesix demo

bench: venv
	$(VPY) bench/render_bench.py

clean:
	rm -rf $(VENV) build *.egg-info
