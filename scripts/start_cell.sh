#!/usr/bin/env bash
# Starts the cell's long-running nodes (plant, trajectory, controller) in the background.
# Usage: scripts/start_cell.sh [--params DIR] [--set NAME=YAML]... [--memory FILE]
#          [--namespace NS]
# Refuses a ROS_DOMAIN_ID (and namespace) that already has a cell. Logs and pids:
# runs/cell_<ROS_DOMAIN_ID>[_<NS>]/ (stop it with the same --namespace).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
ensure_built
exec "$PY" -m scara_cell.cell start "$@"
