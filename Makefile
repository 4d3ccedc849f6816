# Two commands set up a fresh clone and use it: `make demo` (the main job) and `make test`.
# Both bootstrap what they need (Debian packages, .venv, the package with its extras) and are idempotent.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TF2_MSGS := $(VENV)/share/tf2_msgs/eventbot-sources.sha256
# chromium: the headless browser the live-view test drives (tests/integration/test_live_view.py)
DEB_PACKAGES := libusb-1.0-0 libgl1 libgomp1 chromium
OUT ?= out

.PHONY: all setup deps demo test lint format bench clean

all: test

deps:
	@bash scripts/install-deb.sh $(DEB_PACKAGES)

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory deps
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev,ros,cluster]"
	@touch $(STAMP)

# tf2_msgs (the messages of /tf) generated from ros/tf2_msgs into the venv; a failed build warns and carries on
$(TF2_MSGS): $(STAMP) $(wildcard ros/tf2_msgs/*.xml ros/tf2_msgs/CMakeLists.txt ros/tf2_msgs/msg/*.msg)
	@bash scripts/build-tf2-msgs.sh $(VENV); touch -c $@

setup: $(STAMP) $(TF2_MSGS)

demo: setup
	$(VENV)/bin/eventbot-mission --world default --seed 0 --out $(OUT)/demo

test: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	EVENTBOT_REQUIRE_ROS=1 $(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: setup
	@for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(OUT) .pytest_cache build *.egg-info
