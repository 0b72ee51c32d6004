# MOSTS workspace. The two commands: `make demo` and `make test` (both set up first).
SHELL := /bin/bash
.DEFAULT_GOAL := help
ENV := source tools/env.sh
PYTEST_ARGS ?=

.PHONY: help setup build demo test test-unit test-integration bench lock clean

help:
	@echo "make setup   - virtual environment with ROS 2 Jazzy wheels (pinned) + colcon build"
	@echo "make demo    - set up, then run the paper's mission through the node graph and the energy account"
	@echo "make test    - set up, build, run every test (unit + integration)"
	@echo "make bench   - benchmarks (figures go in the README)"

setup:
	@bash tools/setup.sh

build: setup

demo: setup
	@$(ENV) && python -m mosts_bringup.demo $(DEMO_ARGS)

test: setup
	@$(ENV) && python -m pytest -p no:cacheprovider $(PYTEST_ARGS) \
	    src/*/test test

test-unit: setup
	@$(ENV) && python -m pytest -p no:cacheprovider $(PYTEST_ARGS) \
	    src/*/test

test-integration: setup
	@$(ENV) && python -m pytest -p no:cacheprovider $(PYTEST_ARGS) test

bench: setup
	@$(ENV) && python tools/bench.py $(BENCH_ARGS)

lock:
	@$(ENV) && (echo '# Pins of every package of the environment (pip constraints).'; pip freeze --exclude-editable | grep -v '^-e') > tools/constraints.txt

clean:
	rm -rf build install log
