# dra_mppi_ros: one-command set-up, tests and runs on Debian 12 (as root: installs what is missing).
#   make setup        system packages, .venv with pinned requirements, catkin workspace in build/ws
#   make test         setup, ruff, catkin_lint, pytest (unit + ROS integration tests)
#   make demo         setup, one simulated crowd run through roslaunch, bag recorded and scored
#   make experiments  RESULTS.md: the paper's Tables I/II, the stress suite, open space, the targets (~60 min: see README)
#   make calibration  rebuild the circle crossings' offline residual sets config/calibration/*.npz (~1 min)
SHELL := /bin/bash
.DEFAULT_GOAL := help

ROOT     := $(abspath .)
VENV     := $(ROOT)/.venv
PY       := $(VENV)/bin/python
WS       := $(ROOT)/build/ws
DEVEL    := $(WS)/devel
STAMPS   := $(ROOT)/build/stamps
ROSENV   := source $(DEVEL)/setup.bash
PKG_PARTS := package.xml CMakeLists.txt setup.py msg cfg scripts src config launch rviz test README.md
PKG_SRCS := package.xml CMakeLists.txt setup.py $(wildcard msg/*.msg) $(wildcard cfg/*.cfg) $(wildcard scripts/*)
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: help setup system-packages test lint unit demo experiments calibration benchmark clean

help:
	@sed -n 's/^#   //p' Makefile

setup: $(STAMPS)/system $(STAMPS)/venv $(STAMPS)/catkin

system-packages: $(STAMPS)/system

# Re-checked on every run (fast: dpkg-query only); installs missing packages as root.
# venv and catkin depend on it order-only, so re-checking rebuilds nothing.
$(STAMPS)/system: FORCE
	@mkdir -p $(STAMPS)
	@PYTHONPATH=$(ROOT)/src /usr/bin/python3 -m dra_mppi_ros.tools.system_packages --install
	@touch $@

$(STAMPS)/venv: requirements.txt | $(STAMPS)/system
	@mkdir -p $(STAMPS)
	[ -x $(PY) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	@touch $@

$(STAMPS)/catkin: $(PKG_SRCS) $(STAMPS)/venv
	@# The package in the workspace is a folder of links to the package's parts (not a link to the
	@# repository, which holds build/ and .venv/: rosrun's search would loop through them).
	@rm -rf $(WS)/src/dra_mppi_ros && mkdir -p $(WS)/src/dra_mppi_ros
	@for part in $(PKG_PARTS); do ln -sfn $(ROOT)/$$part $(WS)/src/dra_mppi_ros/$$part; done
	cd $(WS) && catkin_make --source src --build build -DPYTHON_EXECUTABLE=$(PY) -DCATKIN_ENABLE_TESTING=OFF \
	  -DCMAKE_BUILD_TYPE=Release > $(ROOT)/build/catkin_make.log 2>&1 \
	  || { tail -40 $(ROOT)/build/catkin_make.log; exit 1; }
	@touch $@

FORCE:

lint: setup
	$(VENV)/bin/ruff check src scripts test
	@# Noetic robots run Python 3.8: no 3.9+ API may slip into the package or its scripts.
	$(VENV)/bin/vermin -q -t=3.8- --violations --no-tips --eval-annotations src scripts
	@# rosdep has no database offline: catkin_lint then ignores unknown dependencies (warned on stderr).
	$(VENV)/bin/catkin_lint --strict -W2 --offline $(WS)/src/dra_mppi_ros

unit: setup
	$(ROSENV) && DRA_MPPI_ROS_REQUIRE_ROS=1 $(PY) -m pytest test  # exit 5 (no tests collected) fails like any error

test: setup lint unit

demo: setup
	$(ROSENV) && $(PY) scripts/demo $(ARGS)

experiments: setup
	$(ROSENV) && $(PY) scripts/run_paper_experiments $(ARGS)  # e.g. make experiments ARGS="--quick"

# The residual sets that scenarios name in predictor_overrides (calibration.offline: calibration/<scenario>.npz,
# test/test_offline_calibration.py holds them to that name): 20 DRA-MPPI calibration runs per scenario on seeds
# 50000-50019 (no table and no tuning run uses them), their offline set off, replayed through the predictor
# (scripts/calibrate_predictor; README, "Offline calibration").
CALIBRATED := $(basename $(notdir $(shell grep -l '^ *offline: *calibration/' config/scenarios/*.yaml)))
calibration: setup
	mkdir -p config/calibration
	$(ROSENV) && for s in $(CALIBRATED); do \
	  $(PY) scripts/calibrate_predictor --scenario config/scenarios/$$s.yaml --runs 20 --run-seed 50000 \
	    --bags results/calibration/$$s --jobs 2 --out config/calibration/$$s.npz || exit 1; done

benchmark: setup
	$(ROSENV) && $(PY) scripts/benchmark_planner

clean:
	rm -rf build .pytest_cache .ruff_cache
