#!/usr/bin/env bash
# One-command, idempotent set-up of the fgs emulator:
#   1. .venv from the system python3 (3.11)        [skipped with FGS_SYSTEM_ROS=1]
#   2. pip install -r requirements.txt -c constraints.txt
#   3. repair the ros-jazzy wheels' baked-in CMake paths (tools/repair_wheel_cmake.py)
#   4. colcon build --symlink-install of ros2_ws
# Every step is guarded by a stamp (a hash of its inputs); a re-run with
# nothing changed does nothing and takes about a second.
#
# FGS_SYSTEM_ROS=1: ROS 2 Jazzy is installed system-wide (/opt/ros/jazzy, e.g.
# the ros:jazzy-ros-base image). No venv, no ros-jazzy wheels; the remaining
# Python requirements are pip-installed into the system interpreter.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
WS="$ROOT/ros2_ws"
FGS_SYSTEM_ROS="${FGS_SYSTEM_ROS:-0}"
FGS_VENV="${FGS_VENV:-$ROOT/.venv}"
FGS_PYTHON="${FGS_PYTHON:-python3}"

say() { printf '[setup] %s\n' "$*"; }

# Several make runs may share one working tree: serialise the set-up.
if command -v flock >/dev/null 2>&1; then
    exec 9>"$ROOT/.fgs-setup.lock"
    if ! flock -n 9; then
        say "waiting for another set-up in $ROOT to finish"
        flock 9
    fi
fi

hash_files() {  # sha256 over names + contents of the given files, stable order
    local f
    for f in "$@"; do
        printf '%s\0' "$f"
        cat "$f"
    done | sha256sum | cut -d' ' -f1
}

# ---------------------------------------------------------------- 1+2+3: Python deps
if [ "$FGS_SYSTEM_ROS" = 1 ]; then
    if [ ! -f /opt/ros/jazzy/setup.bash ]; then
        echo "FGS_SYSTEM_ROS=1 but /opt/ros/jazzy/setup.bash is missing" >&2
        exit 1
    fi
    set +u; . /opt/ros/jazzy/setup.bash; set -u
    PY=python3
    DEPS_STAMP="$WS/.deps-system.stamp"
    deps_hash="$(hash_files requirements-system.txt)"
    if [ "$(cat "$DEPS_STAMP" 2>/dev/null || true)" != "$deps_hash" ]; then
        say "pip install -r requirements-system.txt (system ROS mode)"
        "$PY" -m pip install --break-system-packages -r requirements-system.txt
        mkdir -p "$WS"; echo "$deps_hash" > "$DEPS_STAMP"
    else
        say "python requirements up to date (system ROS mode)"
    fi
else
    if [ ! -x "$FGS_VENV/bin/python" ]; then
        ver="$("$FGS_PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
        if [ "$ver" != 3.11 ]; then
            echo "need CPython 3.11 for the ros-jazzy-* wheels (cp311); $FGS_PYTHON is $ver" >&2
            echo "set FGS_PYTHON=/path/to/python3.11" >&2
            exit 1
        fi
        say "creating $FGS_VENV from $(command -v "$FGS_PYTHON") ($ver)"
        "$FGS_PYTHON" -m venv "$FGS_VENV"
    fi
    PY="$FGS_VENV/bin/python"
    DEPS_STAMP="$FGS_VENV/.fgs-deps.stamp"
    deps_hash="$(hash_files requirements.txt constraints.txt tools/repair_wheel_cmake.py)"
    if [ "$(cat "$DEPS_STAMP" 2>/dev/null || true)" != "$deps_hash" ]; then
        say "pip install -r requirements.txt -c constraints.txt  (into $FGS_VENV)"
        "$PY" -m pip install --disable-pip-version-check -q -r requirements.txt -c constraints.txt
        say "repairing the wheels' baked-in CMake paths"
        "$PY" tools/repair_wheel_cmake.py
        echo "$deps_hash" > "$DEPS_STAMP"
    else
        say "venv up to date ($FGS_VENV)"
    fi
    # shellcheck disable=SC1091
    set +u; . "$FGS_VENV/bin/activate"; set -u
    export CMAKE_PREFIX_PATH="$FGS_VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
    export AMENT_PREFIX_PATH="$FGS_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi

# ---------------------------------------------------------------- 4: colcon build
# Inputs of the build: the package files. With --symlink-install the Python
# sources of fgs_nodes (fgs_nodes/fgs_nodes/**.py) are live through symlinks,
# so they are not inputs; setup.py/setup.cfg/package.xml/resource/launch/config
# are, and fgs_nodes/fgs_nodes/executables.py (setup.py's console scripts).
# Everything in fgs_msgs is an input.
build_inputs() {
    find fgs_msgs fgs_nodes -type f \
        ! -path '*/__pycache__/*' ! -name '*.pyc' ! -path '*.egg-info/*' \
        ! \( -path 'fgs_nodes/fgs_nodes/*' -name '*.py' \) \
        | LC_ALL=C sort
    echo fgs_nodes/fgs_nodes/executables.py
    echo tools/bootstrap.sh
}
BUILD_STAMP="$WS/install/.fgs-build.stamp"
# shellcheck disable=SC2046
build_hash="$( { hash_files $(build_inputs); echo "$deps_hash"; echo "$FGS_SYSTEM_ROS"; \
    for l in "$WS"/src/*; do echo "$l -> $(readlink "$l")"; done; } | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$BUILD_STAMP" 2>/dev/null || true)" != "$build_hash" ]; then
    say "colcon build --symlink-install  (in $WS)"
    ( cd "$WS" && colcon build --symlink-install \
        --event-handlers console_cohesion- console_direct- \
        --cmake-args -DPython3_EXECUTABLE="$(command -v "$PY")" -DBUILD_TESTING=OFF \
        -Wno-dev )
    echo "$build_hash" > "$BUILD_STAMP"
else
    say "workspace up to date ($WS/install)"
fi

# ---------------------------------------------------------------- 5: byte-compile fgs_nodes
# Every node process, CLI and test session imports fgs_nodes from its sources (symlinked); with
# PYTHONDONTWRITEBYTECODE set (as on some machines) no import writes their .pyc, and each process would
# compile them again. compileall writes what is missing or stale (a no-op re-run only checks the times).
"$PY" -m compileall -q -j 0 fgs_nodes/fgs_nodes >/dev/null
say "done"
