#!/usr/bin/env bash
# Runs the whole test suite (after scripts/setup.sh). Extra arguments go to pytest.
# The workspace is sourced first, as for the cell's scripts: the tests' own rclpy clients
# use the cell's interface package (scara_interfaces) too.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck source=lib.sh
source "$root/scripts/lib.sh"
ensure_built
set +e
"$PY" -m pytest -q "$@" tests
rc=$?
if [ "$rc" -eq 5 ]; then echo "[test] pytest collected no tests" >&2; exit 1; fi
exit "$rc"
