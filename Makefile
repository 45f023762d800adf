# Two commands matter on a fresh machine: `make demo` and `make test`.
# Everything they need is installed here, into .venv, from pinned versions.
SHELL := /bin/bash
PYTHON_BOOT ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
WS := ros2_ws
WS_STAMP := $(WS)/install/.built
PKG_SRCS := $(shell find isp_core isp_*_node isp_bringup -name '*.py' -o -name 'package.xml' -o -name 'setup.cfg' 2>/dev/null)

.PHONY: all venv build demo test lint typecheck unit ros-tests bench clean

all: build

$(STAMP): requirements.txt
	$(PYTHON_BOOT) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==26.3
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation --config-settings editable_mode=compat -e isp_core
	touch $(STAMP)

venv: $(STAMP)

$(WS_STAMP): $(STAMP) $(PKG_SRCS)
	cd $(WS) && source ../$(VENV)/bin/activate && colcon build --symlink-install --event-handlers console_direct- >/dev/null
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
