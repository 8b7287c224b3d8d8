#!/usr/bin/env bash
# Set up hexabio on Debian 12 with CPython 3.11: system packages (when root), .venv from
# tools/requirements.lock, the ROS wheels' CMake fix, the ros_ws build and the numba warm-up.
# Idempotent: each step is skipped while its stamp matches its inputs.
#   HEXABIO_PYTHON=/path/to/python3.11 tools/bootstrap.sh [--browser]
# --browser: also Debian's Chromium and ChromeDriver (the console's browser tests).
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=$ROOT/.venv
WS=$ROOT/ros_ws
VENV_STAMP=$VENV/.hexabio-requirements.sha256
BUILD_STAMP=$WS/install/.hexabio-src.sha256

say() { echo "bootstrap: $*" >&2; }
die() { say "error: $*"; exit 1; }
digest() { sha256sum | cut -d' ' -f1; }
is_py311() { "$1" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; }

pick_python() {
    local candidates=("${HEXABIO_PYTHON:-python3.11}") py
    [[ -z ${HEXABIO_PYTHON:-} ]] && candidates+=(python3)
    for py in "${candidates[@]}"; do
        if command -v "$py" >/dev/null && is_py311 "$py"; then
            "$py" -c 'import sys; print(sys.executable)'  # the interpreter, not a shim
            return
        fi
    done
    die "no CPython 3.11 found (tried ${candidates[*]}); set HEXABIO_PYTHON"
}

install_system_packages() {  # $1: the python that will run (or create) the venv
    local missing=() tool
    if [[ ! -x $VENV/bin/python ]]; then
        "$1" -c 'import ensurepip, venv' 2>/dev/null || missing+=(python3-venv)
    fi
    "$1" -c 'import os, sys, sysconfig
sys.exit(not os.path.isfile(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' \
        || missing+=(python3-dev)
    for tool in cmake g++ make; do
        command -v "$tool" >/dev/null || missing+=("$tool")
    done
    if ((BROWSER)); then
        [[ -x /usr/bin/chromium ]] || missing+=(chromium)
        [[ -x /usr/bin/chromedriver ]] || missing+=(chromium-driver)
    fi
    ((${#missing[@]})) || return 0
    [[ $(id -u) == 0 ]] || die "missing Debian packages: ${missing[*]} (run as root to install)"
    say "apt-get install ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}

setup_venv() {
    if [[ ! -x $VENV/bin/python ]]; then
        say "creating .venv with $PYTHON"
        "$PYTHON" -m venv "$VENV"
    fi
    is_py311 "$VENV/bin/python" || die ".venv is not a working CPython 3.11 venv; remove it"
    local want
    want=$(cat "$ROOT/tools/requirements.lock" "$ROOT/tools/fix_ros_wheels.py" | digest)
    [[ $(cat "$VENV_STAMP" 2>/dev/null) == "$want" ]] && return
    say 'installing tools/requirements.lock into .venv'
    "$VENV/bin/python" -m pip install -qq -r "$ROOT/tools/requirements.lock"
    # Every (re)install brings back the wheels' broken CMake exports: fix them in the same step.
    "$VENV/bin/python" "$ROOT/tools/fix_ros_wheels.py"
    echo "$want" >"$VENV_STAMP"
}

build_workspace() {
    local want log
    want=$(cd "$WS" && {
        find src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' -print0 \
            | LC_ALL=C sort -z | xargs -0 -r sha256sum
        cat "$VENV_STAMP"
    } | digest)
    if [[ $(cat "$BUILD_STAMP" 2>/dev/null) == "$want" ]] && all_installed; then
        return
    fi
    say 'building ros_ws'
    log=$(mktemp)
    # Build against the venv's wheels alone, whatever overlay the calling shell has sourced.
    if ! (cd "$WS" && env -u COLCON_PREFIX_PATH -u PYTHONPATH -u LD_LIBRARY_PATH \
            -u _ROS_WHEELS_BOOTSTRAP_COMPLETE \
            AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH" \
            "$VENV/bin/colcon" build --base-paths src \
            --event-handlers console_direct- \
            --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python") \
            >"$log" 2>&1; then
        tail -n 60 "$log" >&2
        die "colcon build failed (logs: ros_ws/log/latest_build/)"
    fi
    rm -f "$log"
    warm_up
    echo "$want" >"$BUILD_STAMP"
}

all_installed() {  # every package under ros_ws/src has its install directory
    local xml pkg
    for xml in "$WS"/src/*/package.xml; do
        pkg=$(sed -n 's:.*<name>\(.*\)</name>.*:\1:p' "$xml" | head -n 1)
        [[ -d $WS/install/$pkg ]] || return 1
    done
}

warm_up() {  # pre-compiles the numba kernels into their cache: every hexabio_*.warmup module
    (
        # shellcheck source=tools/env.sh
        source "$ROOT/tools/env.sh"
        local module
        for module in hexabio_kinematics.warmup hexabio_control.warmup hexabio_sim.warmup \
                hexabio_preload.warmup; do
            if python -c 'import importlib.util, sys
sys.exit(importlib.util.find_spec(sys.argv[1]) is None)' "$module"; then
                say "warming up numba kernels ($module)"
                python -m "$module"
            fi
        done
    )
}

# One bootstrap at a time per checkout: two concurrent colcon builds (a test run started
# while another builds) would overwrite each other's install space.
BROWSER=0
for arg in "$@"; do
    case $arg in
        --browser) BROWSER=1 ;;
        *) die "unknown option $arg (usage: tools/bootstrap.sh [--browser])" ;;
    esac
done
exec 9>"$WS/.bootstrap.lock"
flock 9
if [[ -x $VENV/bin/python ]]; then PYTHON=$VENV/bin/python; else PYTHON=$(pick_python); fi
install_system_packages "$PYTHON"
setup_venv
build_workspace
say "ready (${SECONDS}s)"
