#!/usr/bin/env bash
# Installs everything the project needs into .venv (idempotent) and builds ros_ws/.
# Usage: scripts/setup.sh            (quiet; re-runs are fast when nothing changed)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
py="${PYTHON:-python3.11}"
command -v "$py" >/dev/null || py=python3
stamp=.venv/.requirements.sha
want="$(sha256sum requirements.txt | cut -d' ' -f1)"
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "[setup] creating .venv and installing pinned requirements (the first time: minutes)" >&2
  "$py" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  echo "$want" > "$stamp"
fi
# The ROS-free cores import straight from src/ (no copy to go stale).
site="$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
printf '%s\n' "$root/src/scara_common" "$root/src/scara_sim" "$root/src/scara_traj" "$root/src/scara_control" \
  "$root/src/scara_cell" "$root/src/scara_study" \
  > "$site/scara_src.pth"
# scara_control's distribution metadata (its entry points: the control laws, group
# 'scara.laws', docs/laws.md): an editable install, so the code stays the src/ tree's.
# Re-run when its setup files change (a new entry point); a no-op otherwise.
laws_stamp=.venv/.scara_control.sha
laws_want="$(cat src/scara_control/setup.py src/scara_control/setup.cfg | sha256sum | cut -d' ' -f1) $root"
if [ "$(cat "$laws_stamp" 2>/dev/null)" != "$laws_want" ]; then
  echo "[setup] registering scara_control's entry points (pip install -e src/scara_control)" >&2
  .venv/bin/python -m pip install -q --no-deps --no-build-isolation -e src/scara_control
  echo "$laws_want" > "$laws_stamp"
fi
# The compiled plant step (src/scara_step: C++17 against the pin wheel's headers; optional:
# without it integrator.implementation 'auto' runs the Python step). Built once per source
# and requirements state; a missing compiler or a failed build is one log line, not a failure.
ext_stamp=.venv/.scara_step.sha
ext_want="$(cat src/scara_step/scara_step.cpp src/scara_step/setup.py \
  src/scara_step/pyproject.toml requirements.txt | sha256sum | cut -d' ' -f1)"
ext_had="$(cat "$ext_stamp" 2>/dev/null || true)"
if [ "$ext_had" = "failed $ext_want" ]; then
  echo "[setup] compiled plant step: its last build failed (.venv/scara_step-build.log; rm $ext_stamp to retry): the plant runs the Python step" >&2
elif [ "$ext_had" != "$ext_want" ]; then
  cc="${CC:-$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_config_var("CC"))')}"
  .venv/bin/python -m pip uninstall -q -y scara_step >/dev/null 2>&1 || true  # stale build
  if ! echo 'int main() { return 0; }' | $cc -x c++ -std=c++17 - -o /dev/null 2>/dev/null; then
    echo "[setup] no C++17 compiler ('$cc'): compiled plant step not built, the plant runs the Python step" >&2
  else
    echo "[setup] building the compiled plant step src/scara_step (C++, 1-2 minutes)" >&2
    rm -rf src/scara_step/build
    if .venv/bin/python -m pip install -q --no-build-isolation --no-deps src/scara_step \
        > .venv/scara_step-build.log 2>&1; then
      echo "$ext_want" > "$ext_stamp"
    else
      echo "failed $ext_want" > "$ext_stamp"
      echo "[setup] compiled plant step failed to build (.venv/scara_step-build.log): the plant runs the Python step" >&2
    fi
  fi
fi
# The colcon workspace: installed executables for ros2 run and the integration tests, and
# the interface package scara_interfaces (rosidl; about 2 CPU-minutes the first time).
if [ -x scripts/build_ws.sh ]; then scripts/build_ws.sh; fi
echo "[setup] ready: $root/.venv" >&2
