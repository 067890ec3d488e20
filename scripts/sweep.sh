#!/usr/bin/env bash
# Parameter sweeps of the batch engine on Dask (docs/sweeps.md):
#   scripts/sweep.sh params/sweeps/smoke.yaml --out runs/sweep_smoke [--workers N]
#   scripts/sweep.sh report runs/sweep_smoke
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export MPLBACKEND="${MPLBACKEND:-Agg}"
exec "$root/.venv/bin/python" -m scara_study.sweep "$@"
