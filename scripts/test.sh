#!/usr/bin/env bash
# Install udga with its test extras into the current Python and run the whole test suite.
#   bash scripts/test.sh [pytest args...]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
PIP=("$PY" -m pip install --quiet --disable-pip-version-check)
"${PIP[@]}" -e ".[test]"
# The official nuScenes devkit, only for the agreement tests (metric and synthetic-root
# loading). It pins numpy<2, so it is installed without its dependencies, and only the
# few modules its importers need are added. Tests skip it when absent; here it is present.
"${PIP[@]}" --no-deps "nuscenes-devkit==1.2.0"
"${PIP[@]}" matplotlib cachetools scikit-learn
# Two workers of one CPU thread each on a 2-core machine (PYTEST_WORKERS=0: one process, two threads). Each worker takes
# whole test files (--dist loadfile), so a module's fixtures (its tiny worlds, its trained run) are built once.
WORKERS=${PYTEST_WORKERS:-2}
if [ "$WORKERS" -gt 0 ]; then
    export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
    exec "$PY" -m pytest -n "$WORKERS" --dist loadfile "$@"
fi
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}
exec "$PY" -m pytest "$@"
