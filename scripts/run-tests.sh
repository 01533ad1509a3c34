#!/usr/bin/env bash
# Run the whole test suite. ROS traffic stays on loopback: inside a fresh network namespace
# (`unshare -n`, only `lo`, brought up) where the machine allows it, and always with
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (env.sh). pytest's "no tests collected" (exit 5) is
# an error here: a suite that runs nothing must not pass.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
. ./env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg
# Extra arguments go to pytest (e.g. test paths; pytest.ini's testpaths = tests otherwise); the
# 15 slowest tests are listed at the end.
cmd=(python -m pytest -q -p no:cacheprovider --durations=15)
# Tests run on HRSG_TEST_WORKERS parallel pytest-xdist workers (default: cores + 1, since most
# graph and OPC UA tests wait on the clock or a peer as much as they compute; 1 runs them in one
# process; tests/conftest.py orders them longest first and --dist load hands each free worker the
# next one). Each test that starts ROS leases its own ROS_DOMAIN_ID (tests/conftest.py `domain`),
# servers take free ports, outputs go to per-test tmp_path: the tests stay independent.
workers="${HRSG_TEST_WORKERS:-$(( $(nproc) + 1 ))}"
case "$workers" in
  ''|*[!0-9]*|0) echo "run-tests: HRSG_TEST_WORKERS=$workers: expected a whole number >= 1" >&2; exit 2 ;;
esac
if [ "$workers" -gt 1 ]; then cmd+=(-n "$workers" --dist load); fi
cmd+=("$@")
if [ "${HRSG_NO_NETNS:-0}" != "1" ] && unshare -n true 2>/dev/null; then
  echo "run-tests: running inside a private network namespace (unshare -n, lo only)"
  unshare -n bash -c 'ip link set lo up && exec "$@"' _ "${cmd[@]}"
  rc=$?
else
  echo "run-tests: unshare -n not permitted here; running on the host loopback (LOCALHOST discovery)"
  "${cmd[@]}"
  rc=$?
fi
if [ "$rc" -eq 5 ]; then echo "run-tests: ERROR: no tests were collected" >&2; exit 1; fi
exit "$rc"
