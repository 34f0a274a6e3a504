#!/usr/bin/env bash
# Runs every test (core, packages, integration). Fails on any failure and on zero tests run.
#
# The whole suite (no arguments) runs in two phases: the tests that start no ROS node (marker
# `ros` absent: plant, firmware, sweep, ... CPU-bound Python) on two pytest-xdist workers, then
# the ROS graph tests one at a time (their real-time graphs need the machine's cores to
# themselves). With arguments, one pytest run takes them as given.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export MPLBACKEND=Agg
WORKERS="${SDFC_TEST_WORKERS:-2}"

if [ $# -gt 0 ]; then
  python -m pytest -c "$ROOT/pytest.ini" "$@"
  rc=$?
  if [ $rc -eq 5 ]; then
    echo "run_tests: pytest collected no tests - failing on purpose" >&2
    exit 1
  fi
  exit $rc
fi

out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
python -m pytest -c "$ROOT/pytest.ini" -m "not ros" -n "$WORKERS" --dist worksteal 2>&1 | tee "$out/core.log"
rc_core=${PIPESTATUS[0]}
python -m pytest -c "$ROOT/pytest.ini" -m ros 2>&1 | tee "$out/ros.log"
rc_ros=${PIPESTATUS[0]}

# pytest's last line: "==== 682 passed, 3 failed, 18 warnings in 175.82s ===="
count() { grep -E "^=+ .* in [0-9.]+s" "$1" | tail -1 | grep -oE "[0-9]+ $2" | grep -oE "[0-9]+" || echo 0; }
passed=$(( $(count "$out/core.log" passed) + $(count "$out/ros.log" passed) ))
failed=$(( $(count "$out/core.log" failed) + $(count "$out/ros.log" failed) + $(count "$out/core.log" error) + $(count "$out/ros.log" error) ))
echo "run_tests: ${passed} passed, ${failed} failed or in error (no ROS node, ${WORKERS} workers: exit ${rc_core}; ROS graph tests: exit ${rc_ros})"
# each phase must run tests (exit 5: it collected none, e.g. a marker lost) and pass
for rc in $rc_core $rc_ros; do
  if [ $rc -eq 5 ]; then
    echo "run_tests: a phase collected no tests - failing on purpose" >&2
    exit 1
  fi
  if [ $rc -ne 0 ]; then
    exit $rc
  fi
done
exit 0
