#!/usr/bin/env bash
# Create .venv (if missing) and install the project with its test extras, editable.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
# pip byte-compiles what it installs one file at a time; compileall does it on every core
# (-j 0), and leaves out the packages' own test suites (-x), which nothing here imports: on
# the 2-core machine the whole install took 75 s, and 51 s this way.  The bytecode is
# written here once, so that no process compiles a module at its import, even where
# PYTHONDONTWRITEBYTECODE is set.  Files that do not compile (some packages ship test data
# as .py) are left, as pip leaves them.
.venv/bin/python -m pip install --quiet --no-compile -e '.[test]'
.venv/bin/python -m compileall -q -j 0 -x '/tests?/' .venv/lib > /dev/null || true
