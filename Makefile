# Two entry points (README): `make demo` and `make test`; `make lint` runs ruff alone (.ci/run
# does it before the tests). Each bootstraps .venv when missing.
PY ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The real ROS 2 command line (ros2 run/launch/topic/param) for the tests, as wheels of the
# upstream packages in the workplace's shared tools; skipped when a `ros2` is on PATH already.
ROS2CLI ?= $(firstword $(wildcard $(DRIVE_ROS_ROS2CLI) ../shared/tools/ros2cli /work/shared/tools/ros2cli))

.PHONY: demo test lint bench clean

$(STAMP): requirements.txt requirements-test.txt setup.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip==26.3
	$(BIN)/pip install -q -r requirements-test.txt
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	if [ -n "$(ROS2CLI)" ] && ! command -v ros2 >/dev/null; then bash $(ROS2CLI)/install.sh $(VENV); fi
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/drive-ros run config/scenarios/demo.yaml --out out/demo --force
	$(BIN)/drive-ros plot out/demo/bag --out out/demo/step.png

test: $(STAMP)
	$(BIN)/python -m pytest -q test

lint: $(STAMP)
	$(BIN)/ruff check

bench: $(STAMP)
	$(BIN)/python -m drive_ros.benchmark --controllers --plants --sweeps

clean:
	rm -rf $(VENV) out build install log
