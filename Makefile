# Two commands matter on a fresh machine: `make demo` and `make test`.
# Everything they need is installed here, into .venv, from pinned versions.
SHELL := /bin/bash
# The interpreter .venv is made from: the first of these that runs here (the pinned wheels
# support all three; Ubuntu 24.04, Jazzy's platform, has 3.12 only). Or PYTHON_BOOT=...
PYTHON_CANDIDATES := python3.12 python3.11 python3.13
ifeq ($(origin PYTHON_BOOT),undefined)
PYTHON_BOOT := $(firstword $(foreach py,$(PYTHON_CANDIDATES),$(shell $(py) -c '' >/dev/null 2>&1 && echo $(py))))
endif
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
WS := ros2_ws
WS_STAMP := $(WS)/install/.built
# Every package also goes into .venv (editable): its executables land in .venv/bin, where a
# user finds them after `source .venv/bin/activate`, besides ros2_ws/install/<pkg>/lib/<pkg>.
PY_PKGS := isp_core isp_ros_common isp_plant_node isp_controller_node isp_swing_table_node \
	isp_bringup isp_recorder isp_conformance
PKG_SRCS := $(shell find isp_core isp_*_node isp_bringup isp_ros_common isp_recorder isp_conformance -name '*.py' -o -name 'package.xml' -o -name 'setup.cfg' -o -name 'setup.py' 2>/dev/null)

.PHONY: all venv build demo test lint typecheck unit ros-tests bench clean

all: build

$(STAMP): requirements.txt
	@if [ -z "$(PYTHON_BOOT)" ]; then \
		echo "make: none of $(PYTHON_CANDIDATES) runs here; install one (apt install python3.12-venv)" \
			"or give PYTHON_BOOT=/path/to/python3.x" >&2; exit 1; fi
	@echo "make: creating $(VENV) with $(PYTHON_BOOT) ($$($(PYTHON_BOOT) -V 2>&1))"
	$(PYTHON_BOOT) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==26.3
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation --config-settings editable_mode=compat \
		$(foreach pkg,$(PY_PKGS),-e $(pkg))
	touch $(STAMP)

venv: $(STAMP)

$(WS_STAMP): $(STAMP) $(PKG_SRCS)
	cd $(WS) && source ../$(VENV)/bin/activate && colcon build --symlink-install --event-handlers console_direct- >/dev/null
	$(PY) -m isp_core.cli.warm
	touch $(WS_STAMP)

build: $(WS_STAMP)

# The main job: the three-process node graph on the paper's Case 1 in lock-step (BSMC-NN),
# recorded into a rosbag2 (MCAP) bag; prints the metrics table and where the bag is.
demo: build
	rm -rf runs/demo
	source $(WS)/install/setup.bash && $(WS)/install/isp_bringup/lib/isp_bringup/isp-graph \
		--scenario config/scenarios/case1.yaml --out runs/demo --record runs/demo/bag

lint: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: venv
	$(VENV)/bin/mypy

unit: venv
	$(VENV)/bin/pytest tests/core

# pytest exits 5 when it collected no test: that is a failure here, said plainly.
test: build lint typecheck
	@$(VENV)/bin/pytest tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; fi; exit $$rc

bench: build
	$(PY) bench/run_all.py

clean:
	rm -rf $(WS)/build $(WS)/install $(WS)/log
