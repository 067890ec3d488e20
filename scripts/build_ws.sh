#!/usr/bin/env bash
# Builds ros_ws/ with colcon (symlink install: src/ edits are live) so that the packages are
# in the ament index and ros_ws/install/<pkg>/lib/<pkg>/<exe> exist. The executables run
# with the interpreter that ran colcon (.venv's python, in their #! line) once
# ros_ws/install/local_setup.bash is sourced, as ROS 2 intends; the scripts source it.
# Builds from the real src/ (ros_ws/src links to it), so that scara_common can install the
# repository's params/ as share/scara_common/params.
# Idempotent: a no-op (well under a second) when nothing changed.
# SCARA_INSTALL_MODE=copy builds a plain (non-symlink) install instead.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="$root/.venv/bin/python"
ws="$root/ros_ws"
pkgs=(scara_common scara_sim scara_traj scara_control scara_cell)
# the example external controller (docs/protocol.md): `ros2 run scara_external_example ...`
example="$root/examples/external_controller"
mode="${SCARA_INSTALL_MODE:-symlink}"
[ -x "$py" ] || { echo "[build_ws] $py missing: run scripts/setup.sh first" >&2; exit 1; }
mkdir -p "$ws"
[ -L "$ws/src" ] || ln -sfn ../src "$ws/src"
# What the install depends on: package manifests, setup files, resources, params, this script.
stamp_now="$( { echo "$root $mode"; cat "$0"; ls "$root/params";
  for p in "${pkgs[@]}"; do
    cat "$root/src/$p/package.xml" "$root/src/$p/setup.py" "$root/src/$p/setup.cfg"
    ls "$root/src/$p/resource"
    [ "$mode" = symlink ] || find "$root/src/$p" -name '*.py' -newer "$ws/install/.build_ws.sha" 2>/dev/null
  done
  cat "$example/package.xml" "$example/setup.py" "$example/setup.cfg"
  [ "$mode" = symlink ] || find "$example" -name '*.py' -newer "$ws/install/.build_ws.sha" 2>/dev/null
  } | sha256sum | cut -d' ' -f1)"
stamp_file="$ws/install/.build_ws.sha"
if [ "$(cat "$stamp_file" 2>/dev/null)" = "$stamp_now" ]; then exit 0; fi
echo "[build_ws] colcon build ($mode install) of ${pkgs[*]} scara_external_example" >&2
flags=()
[ "$mode" = symlink ] && flags=(--symlink-install)
rm -rf "$ws/build" "$ws/install"
(cd "$ws" && PATH="$root/.venv/bin:$PATH" "$root/.venv/bin/colcon" --log-base "$ws/log" build \
  "${flags[@]}" --base-paths "$root/src" "$example" --build-base build --install-base install \
  --event-handlers console_direct- >/dev/null)
echo "$stamp_now" > "$stamp_file"
