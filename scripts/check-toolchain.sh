#!/usr/bin/env bash
# Stop at once, naming what is missing and how to get it, if the build toolchain is not there.
# Usage: check-toolchain.sh PYTHON. Uses only shell builtins plus the interpreter itself.
PY="${1:-python3.11}"
fail() { echo "setup: ERROR: $*" >&2; exit 1; }
if ! command -v "$PY" >/dev/null 2>&1 || ! "$PY" -c 'pass' >/dev/null 2>&1; then
  fail "Python 3.11 not found or not runnable (looked for '$PY').
  The ROS 2 Jazzy wheels are built for CPython 3.11 only. Install it (Debian/Ubuntu:
  'apt-get install python3.11 python3.11-venv python3.11-dev', or pyenv: 'pyenv install 3.11'),
  or point HRSG_PYTHON at a 3.11 interpreter."
fi
ver="$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
[ "$ver" = "3.11" ] || fail "'$PY' is Python $ver, but Python 3.11 is required (set HRSG_PYTHON=/path/to/python3.11)."
"$PY" -c 'import venv, ensurepip' >/dev/null 2>&1 \
  || fail "'$PY' lacks the venv/ensurepip modules ('apt-get install python3.11-venv')."
command -v cmake >/dev/null 2>&1 || fail "cmake not found: needed to build hrsg_msgs ('apt-get install cmake')."
{ command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1; } \
  || fail "no C++ compiler (c++ or g++) found: needed to build hrsg_msgs ('apt-get install g++')."
exit 0
