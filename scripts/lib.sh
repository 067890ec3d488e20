# Shared helpers of the cell's scripts (sourced, not run).
# Starts the installed executables with `ros2 run` when ros2 is on PATH, else directly from
# ros_ws/install/<pkg>/lib/<pkg>/<exe> with the same arguments; tracks and cleans up the
# processes it started.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
export PYTHONUNBUFFERED=1
install_dir="$root/ros_ws/install"
CELL_PIDS=()

ensure_built() {
  if [ ! -x "$root/.venv/bin/python" ]; then
    echo "run scripts/setup.sh first (no .venv)" >&2; exit 1
  fi
  "$root/scripts/build_ws.sh"
  if command -v ros2 >/dev/null 2>&1 && [ -z "${SCARA_SOURCED:-}" ]; then
    set +u; source "$install_dir/setup.bash"; set -u  # ament index for `ros2 run`
    export SCARA_SOURCED=1
  fi
}

# node_cmd PKG EXE ARGS...: the command line that starts one executable.
node_cmd() {
  local pkg="$1" exe="$2"; shift 2
  if command -v ros2 >/dev/null 2>&1; then
    echo ros2 run "$pkg" "$exe" "$@"
  else
    echo "$install_dir/$pkg/lib/$pkg/$exe" "$@"
  fi
}

# start_node LOG PKG EXE ARGS...: start in the background; its pid in LAST_PID, CELL_PIDS.
start_node() {
  local log="$1"; shift
  local cmd; cmd="$(node_cmd "$@")"
  # shellcheck disable=SC2086
  $cmd >"$log" 2>&1 &
  LAST_PID=$!
  CELL_PIDS+=("$LAST_PID")
}

# stop_pids PID...: SIGINT, then SIGTERM, then SIGKILL after a grace period.
stop_pids() {
  local pid alive
  [ "$#" -gt 0 ] || return 0
  for pid in "$@"; do kill -INT "$pid" 2>/dev/null || true; done
  for _ in $(seq 1 30); do
    alive=0
    for pid in "$@"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && return 0
    sleep 0.1
  done
  for pid in "$@"; do kill -TERM "$pid" 2>/dev/null || true; done
  sleep 1
  for pid in "$@"; do kill -KILL "$pid" 2>/dev/null || true; done
}

cleanup_started() {
  stop_pids "${CELL_PIDS[@]+"${CELL_PIDS[@]}"}"
  CELL_PIDS=()
}

# make_run_params SRC DST OVERRIDES...: copy the params files, applying NAME=YAML overrides
# (controller.*, fuzzy.*, nominal.* -> controller.yaml; disturbance.*, sensor.*, seed ->
# scenario.yaml; path.* -> trajectory.yaml; model/friction/limits/integrator -> plant.yaml).
make_run_params() {
  local src="$1" dst="$2"; shift 2
  mkdir -p "$dst"
  "$root/.venv/bin/python" - "$src" "$dst" "$@" <<'PY'
import shutil, sys
from pathlib import Path
import yaml
src, dst, items = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]
files = {"controller": ("controller.yaml", "controller"),
         "fuzzy": ("controller.yaml", "controller"),
         "nominal": ("controller.yaml", "controller"), "disturbance": ("scenario.yaml", "/**"),
         "sensor": ("scenario.yaml", "/**"), "seed": ("scenario.yaml", "/**"),
         "path": ("trajectory.yaml", "trajectory"), "robot": ("robot.yaml", "/**")}
for f in ("model", "friction", "limits", "integrator"):
    files[f] = ("plant.yaml", "plant")
for name in ("controller", "scenario", "plant", "robot", "trajectory", "coordinator"):
    if (src / f"{name}.yaml").is_file():
        shutil.copy(src / f"{name}.yaml", dst / f"{name}.yaml")
for item in items:
    name, _, value = item.partition("=")
    head = name.split(".")[0]
    if head not in files:
        sys.exit(f"unknown parameter '{name}' (no params file holds '{head}.*')")
    fname, section = files[head]
    doc = yaml.safe_load((dst / fname).read_text())
    node = doc[section]["ros__parameters"]
    parts = name.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = yaml.safe_load(value)
    (dst / fname).write_text(yaml.safe_dump(doc, sort_keys=False))
PY
}

# node_args NODE PARAMS_DIR: the --ros-args of one node of the cell.
node_args() {
  local p="$2"
  case "$1" in
    plant) echo --ros-args --params-file "$p/robot.yaml" --params-file "$p/plant.yaml" \
             --params-file "$p/scenario.yaml" ;;
    trajectory) echo --ros-args --params-file "$p/robot.yaml" --params-file "$p/trajectory.yaml" ;;
    controller) echo --ros-args --params-file "$p/controller.yaml" ;;
    coordinator) echo --ros-args --params-file "$p/coordinator.yaml" -p "params_dir:=$p" ;;
  esac
}
