# One command sets up and runs each job; the virtualenv is created or reused.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: setup run test test-all lint docs bench clean

$(STAMP): setup.cfg setup.py pyproject.toml Makefile
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first: the pinned CPU build is on disk; any other version downloads several GB.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[envs,robosuite,zoo,datasets,benchmark,notebooks,distributed,docs,dev]"
	touch $(STAMP)

setup: $(STAMP)

## The default head-to-head benchmark (CQN vs DrQ-v2+ vs BC, two open Meta-World tasks, 10 demos; about 15 min on 2 cores):
## prints the table and the path of the PNGs (runs/bench/). Running it again resumes or skips the runs.
run: $(STAMP)
	$(PY) -m sb3_c2f.benchmark

## The default test suite (slow tests excluded).
test: $(STAMP)
	$(PY) -m pytest -q -m "not slow" --durations=15

test-all: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m mypy sb3_c2f c2f_envs c2f_episodes

## The docs site (Sphinx: the guides, the notebooks with their outputs, the API reference) in docs/_build/html,
## warnings as errors; then every public name must have an API entry.
docs: $(STAMP)
	$(PY) -m sphinx -E -W --keep-going -n -q -b html docs docs/_build/html
	$(PY) docs/check_api.py docs/_build/html

clean:
	rm -rf $(VENV) build *.egg-info docs/_build docs/notebooks
