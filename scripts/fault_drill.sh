#!/usr/bin/env bash
# Fault drill of the cell (docs/ros.md, "Faults"): every fault case through the user's
# scripts; prints a markdown table. Usage: scripts/fault_drill.sh [--runs 20] [--json F]
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
ensure_built
exec "$PY" "$root/scripts/fault_drill.py" "$@"
