#!/usr/bin/env bash
# Parameter sweeps of the batch engine on Dask, or as goals on running cells (docs/sweeps.md):
#   scripts/sweep.sh params/sweeps/smoke.yaml --out runs/sweep_smoke [--workers N]
#   scripts/sweep.sh params/sweeps/smoke.yaml --out runs/sweep_ros --engine ros --cells 41,42
#   scripts/sweep.sh report runs/sweep_smoke
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export MPLBACKEND="${MPLBACKEND:-Agg}"
for a in "$@"; do  # --engine ros: the workspace (scara_interfaces, the cells' executables)
  if [ "$a" = ros ] || [ "$a" = --engine=ros ]; then
    source "$root/scripts/lib.sh"
    ensure_built
    break
  fi
done
exec "$root/.venv/bin/python" -m scara_study.sweep "$@"
