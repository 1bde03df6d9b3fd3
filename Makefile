# ReaTHM-CDPR: two commands on a fresh clone.
#   make demo   set everything up, run the full graph against the simulator, record, report
#   make test   set everything up and run the tests
# Set-up is incremental: when .venv is current it costs seconds.

PYTHON ?= python3
SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -ec
# pip's notes about this machine's unused package mirrors are noise; errors still show and fail.
QUIET_PIP := 2>&1 | { grep -v '^WARNING: Location' || true; }
VENV := .venv
BIN := $(VENV)/bin
PY_PACKAGES := reathm_common reathm_allocation reathm_numerical reathm_winch_driver reathm_sim reathm_bringup
MSG_SOURCES := $(wildcard src/reathm_msgs/msg/*.msg src/reathm_msgs/srv/*.srv) \
               src/reathm_msgs/CMakeLists.txt src/reathm_msgs/package.xml
PKG_SOURCES := $(foreach p,$(PY_PACKAGES),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml)

# DDS stays on loopback for everything started from here (../shared/notes/ros2-in-a-venv.md).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
unexport ROS_STATIC_PEERS

.PHONY: setup test demo demo-can bench clean

setup: $(VENV)/.packages

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.requirements: requirements.txt | $(BIN)/python
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements.txt $(QUIET_PIP)
	touch $@

$(VENV)/.msgs: $(VENV)/.requirements $(MSG_SOURCES) tools/build_interfaces.sh
	tools/build_interfaces.sh $(VENV) src/reathm_msgs build/reathm_msgs
	touch $@

$(VENV)/.packages: $(VENV)/.msgs $(PKG_SOURCES)
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
	    $(foreach p,$(PY_PACKAGES),-e src/$(p)) $(QUIET_PIP)
	touch $@

test: setup
	ROS_DOMAIN_ID=0 $(BIN)/python -m pytest test

demo: setup
	ROS_DOMAIN_ID=42 $(BIN)/reathm-demo config/graphs/barge_surge_decay.yaml --out runs/demo

# The J-3 configuration 1 rig on a CAN bus: force_profile -> winch_controller -> canopen_bridge
# -> CiA 402 drive emulated on python-can's virtual bus (in-process with the bridge), ~60 s.
demo-can: setup
	ROS_DOMAIN_ID=43 $(BIN)/reathm-demo config/graphs/demo_can.yaml --out runs/demo-can

bench: setup
	$(BIN)/python bench/allocation.py
	$(BIN)/python bench/winch_controller.py
	$(BIN)/python bench/loop.py

clean:
	rm -rf $(VENV) build runs
