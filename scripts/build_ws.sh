#!/usr/bin/env bash
# Builds ros_ws/ with colcon (symlink install: src/ edits are live) so that the packages are
# in the ament index and ros_ws/install/<pkg>/lib/<pkg>/<exe> exist. The executables run
# with the interpreter that ran colcon (.venv's python, in their #! line) once
# ros_ws/install/local_setup.bash is sourced, as ROS 2 intends; the scripts source it.
# Builds from the real src/ (ros_ws/src links to it), so that scara_common can install the
# repository's params/ as share/scara_common/params.
# Two groups, each rebuilt only when its inputs changed: the ament_python packages (seconds)
# and the interface package scara_interfaces (ament_cmake + rosidl from .venv's wheels: C,
# C++ and Python type support, about a minute on 2 cores). Sourcing the install also puts
# .venv on AMENT_PREFIX_PATH (scara_interfaces' hook), so that ament_index and
# `ros2 interface show` find the message packages of the wheels.
# Idempotent: a no-op (well under a second) when nothing changed.
# SCARA_INSTALL_MODE=copy builds a plain (non-symlink) install instead.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
py="$venv/bin/python"
ws="$root/ros_ws"
py_pkgs=(scara_common scara_sim scara_traj scara_control scara_cell scara_external_example)
if_pkgs=(scara_interfaces)
# the example external controller (docs/protocol.md): `ros2 run scara_external_example ...`,
# an ament_python package outside src/
example="$root/examples/external_controller"
mode="${SCARA_INSTALL_MODE:-symlink}"
[ -x "$py" ] || { echo "[build_ws] $py missing: run scripts/setup.sh first" >&2; exit 1; }
mkdir -p "$ws"
[ -L "$ws/src" ] || ln -sfn ../src "$ws/src"
# What each install depends on: package manifests, setup files, resources, params,
# interface files, the pinned wheels, this script.
py_stamp="$( { echo "$root $mode"; cat "$0"; ls "$root/params";
  for p in "${py_pkgs[@]}"; do
    d="$root/src/$p"; [ "$p" = scara_external_example ] && d="$example"
    cat "$d/package.xml" "$d/setup.py" "$d/setup.cfg"
    ls "$d/resource"
    [ "$mode" = symlink ] || find "$d" -name '*.py' -newer "$ws/install/.build_ws.py.sha" 2>/dev/null
  done; } | sha256sum | cut -d' ' -f1)"
if_stamp="$( { echo "$root $mode"; cat "$0" "$root/requirements.txt";
  for p in "${if_pkgs[@]}"; do
    find "$root/src/$p" -type f \( -name package.xml -o -name CMakeLists.txt -o -name '*.msg' \
      -o -name '*.srv' -o -name '*.action' -o -name '*.in' \) | sort | while read -r f; do
      echo "$f"; cat "$f"; done
  done; } | sha256sum | cut -d' ' -f1)"
build=()
[ "$(cat "$ws/install/.build_ws.py.sha" 2>/dev/null)" = "$py_stamp" ] || build+=("${py_pkgs[@]}")
if [ "$(cat "$ws/install/.build_ws.if.sha" 2>/dev/null)" != "$if_stamp" ]; then
  if [ -f "$venv/share/rosidl_default_generators/cmake/rosidl_default_generatorsConfig.cmake" ] \
      && [ -d "$venv/share/ament_cmake/cmake" ]; then
    build+=("${if_pkgs[@]}")
  else  # a .venv made before requirements.txt pinned them: scripts/setup.sh installs them
    echo "[build_ws] ${if_pkgs[*]} not built: .venv has no ament_cmake and" \
      "rosidl_default_generators (run scripts/setup.sh)" >&2
  fi
fi
[ "${#build[@]}" -gt 0 ] || exit 0
echo "[build_ws] colcon build ($mode install) of ${build[*]}" >&2
flags=()
[ "$mode" = symlink ] && flags=(--symlink-install)
# a fresh build of each group; packages no longer in src/ leave the install
mkdir -p "$ws/install"
rm -f "$ws/install/.build_ws.sha"  # the stamp of the one-group builds before
for d in "$ws/install"/*/ "$ws/build"/*/; do
  [ -d "$d" ] || continue
  n="$(basename "$d")"
  case " ${py_pkgs[*]} ${if_pkgs[*]} " in *" $n "*) ;; *) rm -rf "$ws/install/$n" "$ws/build/$n";; esac
done
for p in "${build[@]}"; do rm -rf "$ws/build/$p" "$ws/install/$p"; done
# the wheels' prefix (.venv/share/<pkg>/cmake, .venv/share/ament_index) is the underlay;
# colcon's warning that it has no local_setup file is dropped (it never has one)
(cd "$ws" && PATH="$venv/bin:$PATH" \
  CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" \
  AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" \
  "$venv/bin/colcon" --log-base "$ws/log" build \
  "${flags[@]}" --base-paths "$root/src" "$example" --build-base build --install-base install \
  --packages-select "${build[@]}" --event-handlers console_direct- \
  --cmake-args -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF \
  2> >(grep -v "^\[[0-9.]*s\] WARNING:colcon.colcon_ros.prefix_path.ament:The path '$venv' " >&2) \
  >/dev/null)
case " ${build[*]} " in *" ${py_pkgs[0]} "*) echo "$py_stamp" > "$ws/install/.build_ws.py.sha";; esac
case " ${build[*]} " in *" ${if_pkgs[0]} "*) echo "$if_stamp" > "$ws/install/.build_ws.if.sha";; esac
