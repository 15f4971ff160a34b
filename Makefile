# Two commands for a new user: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv test demo bench clean

venv: $(STAMP)

$(STAMP): setup.py setup.cfg requirements.txt requirements-ros.txt
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q -r requirements.txt
	@# The ROS wheels only where rclpy is not already importable (e.g. no sourced ROS install).
	@$(VPY) -c "import rclpy" 2>/dev/null || $(VPY) -m pip install -q -r requirements-ros.txt
	$(VPY) -m pip install -q --no-deps -e .
	@touch $(STAMP)

test: venv
	$(VPY) -m pytest -q test

demo: venv
	$(VENV)/bin/fivesix demo

bench: venv
	$(VPY) bench/render_bench.py

clean:
	rm -rf $(VENV) build *.egg-info
