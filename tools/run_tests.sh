#!/usr/bin/env bash
# Runs every test (core, packages, integration). Fails on any failure and on zero tests run.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export MPLBACKEND=Agg
python -m pytest -c "$ROOT/pytest.ini" "$@"
rc=$?
if [ $rc -eq 5 ]; then
  echo "run_tests: pytest collected no tests - failing on purpose" >&2
  exit 1
fi
exit $rc
