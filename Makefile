# The two commands of the README quick start.  Each sets up .venv (once, and
# again whenever pyproject.toml changes) and then runs.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: demo test bench latency clean-venv

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)   ## the main job: train + evaluate everything on the embedded data -> runs/demo/ (ARGS="--results docs/results.md" also refreshes docs/results.md)
	$(VENV)/bin/python -m jaxfollow.demo $(ARGS)

test: $(STAMP)   ## the test suite (what CI runs)
	$(VENV)/bin/python -m pytest -q -n 2 --dist loadfile $(ARGS)

bench: $(STAMP)  ## every speed figure in one run -> runs/bench/ (not part of CI; adds numba for the compiled-loop reference; ARGS="--readme README.md --doc docs/benchmarks.md" regenerates those)
	$(VENV)/bin/pip install --quiet -c constraints.txt -e '.[dev,bench]'
	$(VENV)/bin/python -m jaxfollow.benchmarks.suite $(ARGS)

latency: $(STAMP)  ## latency suite: inference, planner, EKF, control step, training speed -> runs/latency/ (ARGS=--full: batch 256, thesis-size DMMGAN)
	$(VENV)/bin/python -m jaxfollow.benchmarks.latency $(ARGS)

clean-venv:
	rm -rf $(VENV)
