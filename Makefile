# quadruped_grasp: `make demo`, `make test`, `make bench` each set up .venv first (idempotent).
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-$(shell cat requirements.lock setup.py quadruped_grasp/nodes.py 2>/dev/null | sha1sum | cut -c1-12)
GL_PACKAGES := libegl1 libgl1-mesa-dri libopengl0
# scripts/build_interfaces.sh compiles tf2_msgs, control_msgs and vision_msgs (issues 32, 33)
BUILD_PACKAGES := cmake g++
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
export PYTHONPATH := $(CURDIR)$(if $(PYTHONPATH),:$(PYTHONPATH))
PYTEST_ARGS ?=

.PHONY: all install sysdeps demo demo-far demo-reach demo-clear demo-controllers test test-squeezed test-all fuzz flake-check bench bench-gdc-nets bench-clear lint format clean

all: test

sysdeps:
	@missing=""; for p in $(GL_PACKAGES) $(BUILD_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing headless GL libraries and build tools:$$missing"; \
	    DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else \
	    echo "MuJoCo headless rendering and the interface build need:$$missing"; \
	    echo "run: sudo apt-get update && sudo apt-get install -y $(GL_PACKAGES) $(BUILD_PACKAGES)"; exit 1; \
	  fi; \
	fi

$(STAMP): requirements.lock setup.py quadruped_grasp/nodes.py | sysdeps
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python >= 3.11 required")'
	@[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.lock
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	@rm -f $(VENV)/.installed-*; touch $@

# The node executables import the package through its editable install: re-point it here when
# the checkout moved or another clone's install took over .venv (nodes would run that code).
# Then the interface packages not on PyPI (issue 32; skipped at once when built and up to date).
install: sysdeps $(STAMP)
	@(cd / && env -u PYTHONPATH $(CURDIR)/$(PY) -c 'import os, quadruped_grasp as q; raise SystemExit(os.path.dirname(os.path.dirname(q.__file__)) != "$(CURDIR)")') \
	  || { echo "re-installing the editable package for $(CURDIR)"; $(PY) -m pip install -q --no-deps --no-build-isolation -e .; }
	@# tf2_msgs, control_msgs, vision_msgs: built into .venv from interfaces/ unless a real ROS install has them
	@bash scripts/build_interfaces.sh $(VENV)

DEMO_DIR ?= results/demo
SCENARIO_EPISODES ?= 20
# The real-time comparison (issue 29): these scenarios in lockstep, real time and squeezed real time
RT_SCENARIOS ?= static,dts,dbs,dtbs,far
DEMO_SEED ?= 0

# The main job: one dts grasp episode (whole graph, lockstep, shipped models), recorded.
demo: install
	$(PY) -m grasp_eval.scenario_runner run --scenario dts --seed $(DEMO_SEED) --record $(DEMO_DIR)

# Issue 18: one far episode (the bag 1.2-3 m away: the robot looks, walks, stops, grasps), recorded.
DEMO_FAR_DIR ?= results/demo_far
DEMO_FAR_SEED ?= 5
demo-far: install
	$(PY) -m grasp_eval.scenario_runner run --scenario far --seed $(DEMO_FAR_SEED) --record $(DEMO_FAR_DIR)

# One clear episode (issue 33): five bags and distractors on the floor, each bag picked, carried
# on a finger to the drop box and placed, then a search turn (lockstep; the wrist camera's video).
DEMO_CLEAR_DIR ?= results/demo_clear
DEMO_CLEAR_SEED ?= 7
demo-clear: install
	$(PY) -m grasp_eval.scenario_runner run --scenario clear --seed $(DEMO_CLEAR_SEED) --mode lockstep --record $(DEMO_CLEAR_DIR)

# One whole-body reach (issue 18, item 1): the bag 20 cm beyond the squat's reach, the torso leans.
demo-reach: install
	$(PY) -m grasp_eval.scenario_runner run --scenario reach --seed 0 --record results/demo_reach

# The controllers alone: stand, squat, arm waypoints, gripper (PID tracking figures).
demo-controllers: install
	$(PY) -m grasp_eval.controllers_demo

# Two phases: the suite, then the wall-clock real-time checks (marked `serial`) alone, since a
# test beside them is a load they would measure. The first phase runs on two pytest-xdist
# workers where two CPUs are ours (each test its own DDS domain, test/ros_helpers.py), about
# half the time of one process; TEST_WORKERS=0 runs it in one. The DDS timeouts once seen on
# the workers had a graph left by a killed run beside them on a shared domain; a graph and the
# test nodes now end with the process that started them (grasp_launch --exit-with-parent).
# Exit code 5 of the second phase: none selected.
TEST_WORKERS ?= $(shell [ "$$(nproc)" -ge 2 ] && echo 2 || echo 0)
test: install
	$(PY) -m pytest -m "not slow and not serial" -n $(TEST_WORKERS) --dist worksteal $(PYTEST_ARGS)
	$(PY) -m pytest -m "not slow and serial" $(PYTEST_ARGS); rc=$$?; [ $$rc -eq 0 ] || [ $$rc -eq 5 ]

# The fast suite as a machine ~3x slower per core runs it (issue 28): one core, shared with a
# busy process (grasp_eval.squeeze; ../shared/tools/squeeze -n 1 make test does the same).
test-squeezed: install
	$(PY) -m grasp_eval.squeeze -n 1 $(MAKE) --no-print-directory test

test-all: install
	$(PY) -m pytest $(PYTEST_ARGS)

# Every node input with many random generated messages (issue 27): examples per input.
FUZZ_EXAMPLES ?= 300
fuzz: install
	HYPOTHESIS_PROFILE=fuzz FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(PY) -m pytest -q -p no:cacheprovider \
	  test/test_fuzz_inputs.py $(PYTEST_ARGS)

flake-check: install
	bash scripts/flake_check.sh $(or $(RUNS),5)

bench: install
	@mkdir -p results
	$(PY) -m grasp_eval.sim_bench --json results/sim_rtf.json
	$(PY) -m des_lgcnn_grasp.cli bench --threads 2 --runs 100 --weights-dir models/nets --json results/grasp_nets.json
	$(PY) -m grasp_eval.jtp_bench timing --json results/jtp_timing.json
	$(PY) -m grasp_eval.jtp_bench sweep --json results/jtp_sweep.json
	$(PY) -m grasp_eval.jtp_bench visibility --json results/jtp_visibility.json
	$(PY) -m grasp_eval.gdc_eval --n 60 --threads 1 --json results/gdc_latency.json
	$(PY) -m grasp_eval.gdc_eval --n 60 --threads 1 --depth-noise off --json results/gdc_latency_perfect_depth.json
	$(PY) -m grasp_eval.gdc_speed --squeeze --json results/gdc_speed.json
	$(PY) -m grasp_eval.camera_bench --json results/camera_depth_model.json
	$(PY) -m grasp_eval.clearing_bench --squeeze --json results/clearing_timing.json
	$(PY) -m grasp_eval.gdc_eval --approach --n 12 --seed 500 --threads 1 --json results/gdc_approach.json
	$(PY) -m grasp_eval.gdc_eval --approach --n 12 --seed 500 --threads 1 --depth-noise off --json results/gdc_approach_perfect_depth.json
	$(PY) -m grasp_eval.scenario_runner bench --episodes $(SCENARIO_EPISODES) --seed 100 --json results/scenarios.json
	$(PY) -m grasp_eval.scenario_runner bench --scenarios far,far-dtbs --episodes $(SCENARIO_EPISODES) --seed 100 --json results/scenarios_far.json
	$(PY) -m grasp_eval.scenario_runner bench --scenarios reach --episodes $(SCENARIO_EPISODES) --seed 100 --timeout 90 --baseline-param jtp:whole_body:=false --json results/scenarios_reach.json
	$(PY) -m grasp_eval.drive_bench --json results/drive_interface.json
	$(PY) -m grasp_eval.realtime_bench --json results/realtime.json
	$(PY) -m grasp_eval.scenario_runner bench --scenarios $(RT_SCENARIOS) --episodes $(SCENARIO_EPISODES) --seed 300 --json results/scenarios_lockstep.json
	$(PY) -m grasp_eval.scenario_runner bench --mode realtime --scenarios $(RT_SCENARIOS) --episodes $(SCENARIO_EPISODES) --seed 300 --keep-failed results/failed_realtime --json results/scenarios_realtime.json
	$(PY) -m grasp_eval.scenario_runner bench --mode realtime --squeeze --scenarios $(RT_SCENARIOS) --episodes $(SCENARIO_EPISODES) --seed 300 --keep-failed results/failed_realtime_squeezed --json results/scenarios_realtime_squeezed.json
	$(PY) -m grasp_eval.scenario_runner bench --mode realtime --scenarios far,far-dtbs --episodes $(SCENARIO_EPISODES) --seed 100 --keep-failed results/failed_far_realtime --json results/scenarios_far_realtime.json

# Issue 31, item 2: the grasp nets compared in gdc, in the loop (lockstep, the same seeds): the v2
# net (gdc's until issue 31) against the v4 one, both int8. NETS_EPISODES per scenario.
NETS_EPISODES ?= 20
NETS ?= v2-int8=nets/des_lgcnn_rgbd_int8.onnx,v4-int8=nets/v4/des_lgcnn_rgbd_int8.onnx
bench-gdc-nets: install
	@mkdir -p results
	$(PY) -m grasp_eval.gdc_nets_bench --nets $(NETS) --episodes $(NETS_EPISODES) --workers 2 --domain 95 --json results/gdc_nets_in_loop.json

# Issue 33: the clear bench (lockstep), the bag memory's cost choice and the gaze while walking
# against two baselines on the same seeds: nearest-first, and the arm held at home while walking.
# CLEAR_EPISODES seeds (20 for the issue's table: hours on 2 cores).
CLEAR_EPISODES ?= 3
bench-clear: install
	@mkdir -p results
	$(PY) -m grasp_eval.scenario_runner bench --scenarios clear --episodes $(CLEAR_EPISODES) --seed 1 --mode lockstep --workers 2 --domain 97 \
	  --baseline-param nearest=jtp:choice_policy:=nearest --baseline-param home_arm=jtp:gaze:=false \
	  --keep-failed results/failed_clear --json results/clear_bench.json

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: install
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

clean:
	rm -rf build install log .pytest_cache
