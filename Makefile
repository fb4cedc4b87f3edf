# SPDX-License-Identifier: Apache-2.0
# Two commands for a machine without ROS: `make demo` (the main job) and `make test`.
# Each makes the Python environment in .venv first if it is missing or out of date.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.requirements-installed

.PHONY: demo test test-fast bench env fixtures clean

env: $(STAMP)

$(STAMP): requirements.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) -m ujoint_ros.demo

test: $(STAMP)
	$(PY) -m pytest -q test

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not dds and not colcon and not slow" test

bench: $(STAMP)
	$(PY) -m benchmarks.run

fixtures: $(STAMP)
	$(PY) tools/record_fixtures.py

clean:
	rm -rf $(VENV) build install log
