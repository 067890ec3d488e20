#!/usr/bin/env bash
# Republishes a recorded bag with its recorded timing (and /clock); refuses a damaged bag.
# Usage: scripts/replay.sh BAG_FOLDER [--rate R] [--loop]
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
ensure_built
exec "$PY" -m scara_cell.cell replay "$@"
