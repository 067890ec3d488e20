#!/usr/bin/env bash
# Regenerates the paper's study: runs every experiment (15 iterations each) into runs/study,
# then docs/figures/*.png and docs/results.md. Extra arguments go to scara_control.study.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
export MPLBACKEND=Agg
start=$(date +%s)
.venv/bin/python -m scara_control.study --runs runs/study --docs docs "$@"
echo "run_study.sh: $(( $(date +%s) - start )) s"
