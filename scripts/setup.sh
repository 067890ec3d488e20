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
  echo "[setup] creating .venv and installing pinned requirements (about a minute)" >&2
  "$py" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  echo "$want" > "$stamp"
fi
# The ROS-free cores import straight from src/ (no copy to go stale).
site="$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
printf '%s\n' "$root/src/scara_common" "$root/src/scara_sim" "$root/src/scara_traj" "$root/src/scara_control" \
  > "$site/scara_src.pth"
# The colcon workspace: installed executables for ros2 run and the integration tests.
if [ -x scripts/build_ws.sh ]; then scripts/build_ws.sh; fi
echo "[setup] ready: $root/.venv" >&2
