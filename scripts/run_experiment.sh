#!/usr/bin/env bash
# Runs one experiment over the four-node ROS graph (lockstep) and prints the final errors.
# Usage: scripts/run_experiment.sh [--controller NAME] [--iterations N] [--out DIR] [--force]
#          [--periodic] [--non-periodic] [--random-phase] [--noise] [--set NAME=YAML]...
#          [--memory FILE] [--batch] [--realtime] [--params DIR] [--namespace NS]
#          (--help: all options; --namespace NS: the nodes in ROS namespace NS, so cells in
#          two namespaces share one ROS_DOMAIN_ID)
# Writes DIR (default runs/ros_<date>_<time>_<pid>): params/, bags/iteration_NN/,
# summary.json and errors.csv (after every iteration), logs/. Uses ROS_DOMAIN_ID.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
ensure_built
exec "$PY" -m scara_cell.cell run "$@"
