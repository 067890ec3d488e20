#!/usr/bin/env bash
# Stops the nodes scripts/start_cell.sh started for this ROS_DOMAIN_ID (by their pids).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
state="$root/runs/cell_${ROS_DOMAIN_ID:-0}"
if [ ! -s "$state/pids" ]; then
  echo "no cell running for ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}"; exit 0
fi
mapfile -t pids < "$state/pids"
stop_pids "${pids[@]}"
: > "$state/pids"
echo "cell stopped (${#pids[@]} processes)"
