# One-command set-up, tests and demo. From nothing (Debian 12, CPython 3.11):
#   make test    set-up, then ruff, mypy and pytest
#   make demo    set-up, then the demo
# Set-up (tools/setup_env.sh) is incremental: .venv from requirements.lock, the
# ROS wheel fixes, the editable core, and a colcon build of ros2_ws, each
# redone only when what it depends on changed (.setup-stamps/).

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
# Run a command with the workspace's ROS environment (venv + ros2_ws/install).
WS_RUN := source tools/ws_env.sh &&
PYTEST_ARGS ?=

.PHONY: all setup test lint typecheck pytest demo demo-run campaign lock clean distclean help

all: test

help:
	@echo "make setup      create/update .venv, fix the ROS wheels, build ros2_ws"
	@echo "make test       setup + ruff + mypy + pytest (PYTEST_ARGS='-k ...' to select)"
	@echo "make demo       setup + the demo"
	@echo "make campaign   setup + a small offline campaign (4 groups, 4 heights) into out/campaign"
	@echo "make lock       re-resolve tools/requirements.in into requirements.lock"
	@echo "make clean      remove ros2_ws build products and stamps"
	@echo "make distclean  clean + remove .venv"

setup:
	@bash tools/setup_env.sh

# Runs every check even when an earlier one fails, then fails if any failed.
test: setup
	@failed=""; \
	for t in lint typecheck pytest; do \
	  $(MAKE) --no-print-directory $$t || failed="$$failed $$t"; \
	done; \
	if [ -n "$$failed" ]; then echo "[test] FAILED:$$failed"; exit 1; fi; \
	echo "[test] all checks passed (ruff, mypy, pytest)"

lint:
	@echo "[test] ruff check"
	@$(VENV)/bin/ruff check

typecheck:
	@echo "[test] mypy terrain_jump/terrain_jump"
	@$(VENV)/bin/mypy

# tools/run_pytest.sh: the ROS-free tests with ROS imports blocked, then the ROS tests
# in the workspace's environment (each: in parallel, then those paced on the wall clock
# alone). No test collected at all fails.
pytest:
	@bash tools/run_pytest.sh $(PYTEST_ARGS)

demo: setup
	@$(MAKE) --no-print-directory demo-run

# The demo job itself: launch the sim suite, plan 60 mm on poppy seeds and on
# rigid ground over DDS, jump on the simulated rig (/execute_jump), simulate the
# plans, table + plots in out/demo/
demo-run:
	$(VENV)/bin/terrain-jump demo

# A small offline campaign (planner and simulator in-process, one worker per core):
# the paper's three groups plus granular plans on rigid ground, 4 heights each;
# re-running reuses the finished jumps (out/campaign/jumps.jsonl).
CAMPAIGN_ARGS ?= --plan-terrains rigid,poppy_seeds --exec-terrains rigid,poppy_seeds \
	--heights 0.03:0.09:0.02
campaign: setup
	$(VENV)/bin/terrain-jump campaign --fast $(CAMPAIGN_ARGS) --out out/campaign

lock:
	@bash tools/make_lock.sh

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log .setup-stamps

distclean: clean
	rm -rf $(VENV)
