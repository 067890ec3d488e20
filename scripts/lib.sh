# Shared set-up of the cell's scripts (sourced, not run): the environment, the workspace.
# The scripts' logic lives in `python -m scara_cell.cell` (argparse); it starts each node
# with `ros2 run` when ros2 is on PATH, else as ros_ws/install/<pkg>/lib/<pkg>/<exe>.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
export PYTHONUNBUFFERED=1
PY="$root/.venv/bin/python"

# ensure_built: the venv exists, ros_ws/ is built and its local_setup.bash is sourced (the
# ament index for `ros2 run`, the installed packages for the executables).
ensure_built() {
  if [ ! -x "$PY" ]; then
    echo "run scripts/setup.sh first (no .venv)" >&2; exit 1
  fi
  "$root/scripts/build_ws.sh"
  set +u
  # shellcheck disable=SC1091
  source "$root/ros_ws/install/local_setup.bash"
  set -u
}
