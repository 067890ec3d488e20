#!/usr/bin/env bash
# Runs one experiment over the four-node ROS graph (lockstep) and prints the final errors.
# Usage: scripts/run_experiment.sh [--controller NAME] [--iterations N] [--out DIR]
#          [--periodic] [--non-periodic] [--random-phase] [--noise] [--set NAME=YAML]...
#          [--memory FILE] [--batch] [--realtime]
#   --controller  fuzzy_adaptive_ilc (default), d_ilc, pd_ilc, ocl_pd_ilc, feedforward_pd
#   --periodic / --non-periodic / --random-phase   the paper's disturbances (scenario.yaml)
#   --noise       sensor noise;  --set NAME=YAML  any other parameter (e.g. seed=7)
#   --memory FILE controller ILC memory: loaded if present, saved after every iteration
#   --batch       also run the batch engine on the same params and compare the errors
#   --realtime    free-running plant at 1 kHz of wall time instead of lockstep
# Writes DIR (default runs/ros_<date>_<time>): params/, bags/iteration_NN/, summary.json,
# errors.csv, logs/. Uses ROS_DOMAIN_ID from the environment; stops its nodes on exit.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
iterations=15; out=""; memory=""; batch=0; mode=lockstep; sets=()
while [ "$#" -gt 0 ]; do
  case "$1" in
    --controller) sets+=("controller.name=$2"); shift 2 ;;
    --iterations) iterations="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --periodic) sets+=("disturbance.periodic.enabled=true"); shift ;;
    --non-periodic) sets+=("disturbance.non_periodic.enabled=true"); shift ;;
    --random-phase) sets+=("disturbance.random_phase.enabled=true"); shift ;;
    --noise) sets+=("sensor.noise_enabled=true"); shift ;;
    --set) sets+=("$2"); shift 2 ;;
    --memory) memory="$2"; shift 2 ;;
    --batch) batch=1; shift ;;
    --realtime) mode=realtime; shift ;;
    -h|--help) sed -n 2,14p "$0"; exit 0 ;;
    *) echo "unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
ensure_built
out="${out:-$root/runs/ros_$(date +%Y%m%d_%H%M%S)}"
mkdir -p "$out/logs"
out="$(cd "$out" && pwd)"
make_run_params "$root/params" "$out/params" "${sets[@]+"${sets[@]}"}"
trap cleanup_started EXIT
trap 'echo "interrupted" >&2; exit 130' INT TERM
p="$out/params"
extra=()
[ -n "$memory" ] && extra=(-p "memory.file:=$memory")
# shellcheck disable=SC2046
start_node "$out/logs/plant.log" scara_sim plant $(node_args plant "$p") -p "mode:=$mode"
# shellcheck disable=SC2046
start_node "$out/logs/trajectory.log" scara_traj trajectory $(node_args trajectory "$p")
# shellcheck disable=SC2046
start_node "$out/logs/controller.log" scara_control controller $(node_args controller "$p") \
  "${extra[@]+"${extra[@]}"}"
echo "[run_experiment] ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}, $iterations iterations -> $out"
rc=0
# shellcheck disable=SC2046
$(node_cmd scara_control coordinator $(node_args coordinator "$p")) \
  -p "iterations:=$iterations" -p "out_dir:=$out" -p "mode:=$mode" \
  2> >(tee "$out/logs/coordinator.log" >&2) \
  || rc=$?
if [ "$rc" -ne 0 ]; then
  echo "[run_experiment] coordinator failed (exit $rc); node logs in $out/logs" >&2
  exit "$rc"
fi
if [ "$batch" = 1 ]; then
  "$root/.venv/bin/python" -m scara_control.engine --params-dir "$p" \
    --iterations "$iterations" --out "$out/batch" >/dev/null
  "$root/.venv/bin/python" - "$out/summary.json" "$out/batch/summary.json" "$mode" <<'PY'
import json, sys
a, b = (json.load(open(p))["iterations"] for p in sys.argv[1:3])
d = max(abs(x - y) for ia, ib in zip(a, b) for k in ("e_max_deg", "e_rms_deg", "e_ave_deg")
        for x, y in zip(ia[k], ib[k]))
print(f"[run_experiment] ROS ({sys.argv[3]}) vs batch engine (lockstep): max |difference| "
      f"of the errors {d:.2e} deg")
PY
fi
echo "[run_experiment] run folder: $out"
