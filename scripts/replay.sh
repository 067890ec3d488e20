#!/usr/bin/env bash
# Republishes a recorded bag with its recorded timing (and /clock).
# Usage: scripts/replay.sh BAG_FOLDER [--rate R] [--loop]
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
[ "$#" -ge 1 ] || { sed -n 2,3p "$0"; exit 2; }
bag="$(cd "$1" && pwd)"; shift
rate=1.0; loop=false
while [ "$#" -gt 0 ]; do
  case "$1" in
    --rate) rate="$2"; shift 2 ;;
    --loop) loop=true; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
ensure_built
trap cleanup_started EXIT
trap 'exit 130' INT TERM
start_node /dev/stdout scara_control replay --ros-args -p "bag:=$bag" -p "rate:=$rate" \
  -p "loop:=$loop"
wait "$LAST_PID"
