# fgs emulator -- entry points. Every target prints what it does.
#   make setup   create .venv, install pinned requirements, repair the wheels,
#                colcon build ros2_ws (idempotent; a no-op re-run takes ~0.1 s)
#   make test    setup + pytest tests/ in the project environment (PYTEST_WORKERS=4 processes in parallel)
#   make demo    setup + the SuperBIT single- vs multi-star study on the node graph, recorded and evaluated
#                (DEMO_DURATION_S=30 for a shorter run)
#   make clean   remove .venv and the colcon build/install/log trees
#   make image   the container image built with podman and run: demo + a short test selection (tools/image-test.sh)
#
# FGS_SYSTEM_ROS=1 uses a system ROS 2 Jazzy (/opt/ros/jazzy, e.g. the
# ros:jazzy-ros-base image) instead of the venv with the PyPI wheels.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
FGS_SYSTEM_ROS ?= 0
export FGS_SYSTEM_ROS
PYTEST_ARGS ?=
# pytest-xdist workers (the suite's graph runs wait on the wall clock as much as they compute: two more workers
# than cores keep both busy); each test file stays on one worker (its module fixtures run once), the files in
# tests/conftest.py's order (the longest first: --no-loadscope-reorder, else xdist sorts by tests per file). The tests
# marked realtime (wall-clock rates and latencies) run after them, one at a time (two at a time, the
# millisecond bounds of replay, the link bridge and the split graph were missed). The tests marked background
# (CPU only: no graph, no clock) run from the start at idle CPU priority (SCHED_IDLE: only in the cores' time
# the others leave), so their per-test limit is a hang guard of BACKGROUND_TIMEOUT_S.
# Bytecode is written (PYTHONDONTWRITEBYTECODE unset): pytest's rewritten test modules and the .pyc of
# what the suite's thousand processes import are compiled once, not in every process.
PYTEST_WORKERS ?= 4
BACKGROUND_WORKERS ?= 2
BACKGROUND_TIMEOUT_S ?= 1800
IDLE_PRIORITY := $(shell command -v chrt >/dev/null 2>&1 && echo 'chrt --idle 0' || echo 'nice -n 19')
DEMO_DURATION_S ?=
ENV := . ros2_ws/env.sh

.PHONY: help setup test demo clean image

help:
	@sed -n '2,11p' Makefile

setup:
	@echo "==> make setup: venv + pinned requirements + wheel repair + colcon build (tools/bootstrap.sh)"
	@tools/bootstrap.sh

test: setup
	@echo "==> make test: pytest tests/ in the ros2_ws/env.sh environment"
	@$(ENV); rc1=0; rc2=0; rc3=0; bg=$$(mktemp -d); \
	unset PYTHONDONTWRITEBYTECODE; \
	echo "==> make test [$$(date +%T)]: the CPU-only (background) tests at idle CPU priority ($(IDLE_PRIORITY)) all along,"; \
	echo "    their output at the end; the others on $(PYTEST_WORKERS) workers, then the wall-clock (realtime) ones one at a time"; \
	( rc=0; $(IDLE_PRIORITY) python -m pytest tests -n $(BACKGROUND_WORKERS) --dist loadfile -m background --no-loadscope-reorder \
	  -o timeout=$(BACKGROUND_TIMEOUT_S) $(PYTEST_ARGS) > $$bg/out 2>&1 || rc=$$?; echo $$rc > $$bg/rc ) & \
	python -m pytest tests -n $(PYTEST_WORKERS) --dist loadfile --no-loadscope-reorder -m 'not realtime and not background' $(PYTEST_ARGS) || rc1=$$?; \
	echo "==> make test [$$(date +%T)]: the wall-clock (realtime) tests one at a time"; \
	python -m pytest tests -m realtime $(PYTEST_ARGS) || rc2=$$?; \
	echo "==> make test [$$(date +%T)]: the background tests"; wait; cat $$bg/out; \
	rc3=$$(cat $$bg/rc); rm -rf $$bg; \
	echo "==> make test [$$(date +%T)]: done"; \
	if [ $$rc1 -eq 5 ] && [ $$rc2 -eq 5 ] && [ $$rc3 -eq 5 ]; then echo "make test: pytest collected no tests -- failing" >&2; exit 1; fi; \
	for rc in $$rc1 $$rc2 $$rc3; do if [ $$rc -ne 0 ] && [ $$rc -ne 5 ]; then exit $$rc; fi; done

demo: setup
	@echo "==> make demo: the SuperBIT single- vs multi-star study on the ROS 2 node graph (lockstep, 300 s each,"
	@echo "    both FSM projections), one MCAP bag per run under runs/demo, evaluated (reports, figures, study table)"
	@bin/fgs study --graph --geometries superbit --projection both $(if $(DEMO_DURATION_S),--duration-s $(DEMO_DURATION_S)) \
		--evaluate --out runs/demo --json runs/demo/study.json

clean:
	@echo "==> make clean: removing .venv ros2_ws/build ros2_ws/install ros2_ws/log"
	rm -rf .venv ros2_ws/build ros2_ws/install ros2_ws/log ros2_ws/.deps-system.stamp

image:
	@echo "==> make image: podman build of the Dockerfile on a local Debian 12 base, make demo DEMO_DURATION_S=30 and"
	@echo "    a short test selection inside, the figures (tools/image-test.sh; needs root or podman, several minutes)"
	@tools/image-test.sh
