#!/usr/bin/env bash
# Regenerates the paper's study: runs every experiment (15 iterations each) into runs/study,
# then docs/figures/*.png and docs/results.md. Extra arguments go to scara_study.study.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
export MPLBACKEND=Agg
start=$(date +%s)
# The 100-draw mismatch sweep and the sampling-time sweep (resumable: finished points are
# skipped), then docs/sweeps.md; the results page embeds the mismatch section.
scripts/sweep.sh params/sweeps/mismatch100.yaml --out runs/study/sweep_mismatch100
scripts/sweep.sh params/sweeps/sampling_time.yaml --out runs/study/sweep_dt
scripts/sweep.sh study runs/study/sweep_mismatch100 runs/study/sweep_dt --docs docs
# The engine cross-check (open loop), the ZOH floor of the continuous error and the
# robustness table (every learning law, 40 iterations per case); the page reads all three.
.venv/bin/python scripts/mujoco_compare.py --quick --out runs/study/mujoco_compare.json
.venv/bin/python -m scara_study.zoh_floor --json > runs/study/hold_floor.json
.venv/bin/python -m scara_study.robustness --runs runs/study/robust
.venv/bin/python -m scara_study.study --runs runs/study --docs docs "$@"
# The README's animation: a short lockstep cell run (15 iterations, the default fuzzy
# adaptive ILC) recorded into runs/study/ros_cell, its first and last bags side by side.
scripts/run_experiment.sh --iterations 15 --out runs/study/ros_cell --force >/dev/null
scripts/render_bag.sh --run runs/study/ros_cell --out docs/figures/first_last.gif --dpi 70
echo "run_study.sh: $(( $(date +%s) - start )) s"
