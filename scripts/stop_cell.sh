#!/usr/bin/env bash
# Stops the nodes scripts/start_cell.sh started for this ROS_DOMAIN_ID (their process groups).
# Usage: scripts/stop_cell.sh [--namespace NS]   (the namespace the cell was started in)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
ensure_built
exec "$PY" -m scara_cell.cell stop "$@"
