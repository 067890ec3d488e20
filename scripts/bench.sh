#!/usr/bin/env bash
# Runs every scripts/bench_*.py in one run and merges their results into bench/results.json.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export MPLBACKEND=Agg
mkdir -p bench
for b in scripts/bench_*.py; do
  [ -e "$b" ] || continue
  echo "== $b"
  .venv/bin/python "$b"
done
.venv/bin/python - <<'PY'
import json, pathlib
out = {}
for p in sorted(pathlib.Path("bench").glob("results_*.json")):
    out[p.stem.removeprefix("results_")] = json.loads(p.read_text())
pathlib.Path("bench/results.json").write_text(json.dumps(out, indent=2) + "\n")
print("wrote bench/results.json with:", ", ".join(out) or "nothing")
PY
