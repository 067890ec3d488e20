#!/usr/bin/env bash
# Renders recorded iteration(s) as a 3-D animation of their /robot_markers, with the planned
# path and the joint error magnitude (scara_cell.animation).
# Usage: scripts/render_bag.sh BAG [BAG...] [--out FILE.gif|.mp4] [--dpi 60] [--fps 8]
#        scripts/render_bag.sh --run RUN_FOLDER --out FILE.gif   # its first and last bags
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
if [ ! -x "$PY" ]; then echo "run scripts/setup.sh first (no .venv)" >&2; exit 1; fi
exec "$PY" -m scara_cell.animation "$@"
