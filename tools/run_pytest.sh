#!/usr/bin/env bash
# pytest as `make test` runs it, in runs that together run every test once:
#   1. the ROS-free selection (-m "not ros") with nothing of ROS in the environment
#      and ROS imports blocked (TERRAIN_JUMP_NO_ROS=1): the core runs without ROS;
#      a. its tests not marked `timing`, in parallel (pytest-xdist, one worker per
#         core, a test module's tests on one worker: its module fixtures are made once);
#      b. its `timing` tests (paced on the wall clock: tests/core/conftest.py), alone;
#   2. the ROS selection (-m ros) in the workspace's environment (tools/ws_env.sh):
#      a. its tests not marked `timing`, in parallel as 1a (each worker on DDS domains
#         of its own: tests/conftest.py);
#      b. its `timing` tests (real-time jumps, the executor's watchdog), alone.
# Extra arguments go to every run (e.g. -k comms; a -m EXPR is and-ed with each). A run
# that selects nothing is fine as long as another ran something; pytest collecting
# nothing in all of them fails. PYTEST_WORKERS: runs 1a's and 2a's worker count (default
# auto: one per core; 0: no parallel run, as for --pdb).
set -uo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
PY="$ROOT/.venv/bin/python"
# A -m EXPR of the caller is combined with each run's own selection.
user_mark="" args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -m) user_mark="$2"; shift 2 ;;
    -m*) user_mark="${1#-m}"; shift ;;
    *) args+=("$1"); shift ;;
  esac
done
mark() { if [ -n "$user_mark" ]; then echo "($1) and ($user_mark)"; else echo "$1"; fi; }

no_ros() {
  env -u AMENT_PREFIX_PATH -u CMAKE_PREFIX_PATH -u LD_LIBRARY_PATH -u PYTHONPATH \
    -u COLCON_PREFIX_PATH -u TERRAIN_JUMP_WS_ACTIVE TERRAIN_JUMP_NO_ROS=1 "$@"
}
workers=${PYTEST_WORKERS:-auto}
parallel=()
if [ "$workers" != 0 ] && "$PY" -c 'import xdist' 2>/dev/null; then
  parallel=(-n "$workers" --dist loadfile)
fi

echo "[test] pytest, ROS-free selection (-m 'not ros and not timing', ROS imports blocked," \
  "${parallel[*]:-not in parallel})"
no_ros "$PY" -m pytest -m "$(mark 'not ros and not timing')" "${parallel[@]}" "${args[@]}"
core=$?

echo "[test] pytest, ROS-free selection paced on the wall clock (-m 'not ros and timing'," \
  "ROS imports blocked, alone)"
no_ros "$PY" -m pytest -m "$(mark 'not ros and timing')" "${args[@]}"
timing=$?

# One first DDS domain for both ROS runs: the parallel run's workers take the blocks
# after the one of the run alone (tests/suite_support.py, domain_of_worker), so a node
# that lingers after one run is never on a domain of the other.
export TERRAIN_JUMP_TEST_DOMAIN_ID="${TERRAIN_JUMP_TEST_DOMAIN_ID:-$((1 + $$ % 100))}"
# pytest in the workspace's environment (a subshell: this script's stays as it is).
# shellcheck disable=SC1091
with_ros() { (source tools/ws_env.sh && exec "$@"); }
echo "[test] pytest, ROS selection (-m 'ros and not timing', workspace environment," \
  "${parallel[*]:-not in parallel})"
with_ros python -m pytest -m "$(mark 'ros and not timing')" "${parallel[@]}" "${args[@]}"
ros=$?

echo "[test] pytest, ROS selection paced on the wall clock (-m 'ros and timing'," \
  "workspace environment, alone)"
with_ros python -m pytest -m "$(mark 'ros and timing')" "${args[@]}"
ros_timing=$?

# 5 = no test collected: acceptable for some runs of a selection, not for all.
if [ "$core" -eq 5 ] && [ "$timing" -eq 5 ] && [ "$ros" -eq 5 ] && [ "$ros_timing" -eq 5 ]; then
  echo "[test] no test selected" >&2; exit 5
fi
for code in "$core" "$timing" "$ros" "$ros_timing"; do
  if [ "$code" -ne 0 ] && [ "$code" -ne 5 ]; then exit "$code"; fi
done
exit 0
