#!/usr/bin/env bash
# Starts the cell's long-running nodes (plant, trajectory, controller) in the background.
# Usage: scripts/start_cell.sh [--params DIR] [--memory FILE]
# Logs and pids go to runs/cell_<ROS_DOMAIN_ID>/; scripts/stop_cell.sh stops them.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
params="$root/params"; memory=""
while [ "$#" -gt 0 ]; do
  case "$1" in
    --params) params="$2"; shift 2 ;;
    --memory) memory="$2"; shift 2 ;;
    -h|--help) sed -n 2,4p "$0"; exit 0 ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
ensure_built
state="$root/runs/cell_${ROS_DOMAIN_ID:-0}"
mkdir -p "$state"
if [ -s "$state/pids" ]; then
  echo "a cell is already running for ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}: scripts/stop_cell.sh" >&2
  exit 1
fi
extra=()
[ -n "$memory" ] && extra=(-p "memory.file:=$memory")
# shellcheck disable=SC2046
start_node "$state/plant.log" scara_sim plant $(node_args plant "$params")
start_node "$state/trajectory.log" scara_traj trajectory $(node_args trajectory "$params")
start_node "$state/controller.log" scara_control controller \
  $(node_args controller "$params") "${extra[@]+"${extra[@]}"}"
printf '%s\n' "${CELL_PIDS[@]}" > "$state/pids"
echo "cell started (ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}); logs in $state; stop: scripts/stop_cell.sh"
