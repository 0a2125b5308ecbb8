#!/usr/bin/env bash
# The whole test suite against the newest versions pyproject.toml allows, in a fresh virtual environment: run
# it before raising an upper bound or refreshing requirements.lock (scripts/lock.sh). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/_venv.sh
export RERUN_ANALYTICS=0
need_chromium
venv=$(mktemp -d "${TMPDIR:-/tmp}/ascent-latest-XXXXXX")
trap 'rm -rf "$venv"' EXIT
make_venv "$venv/venv" latest
"$venv/venv/bin/python" -m pip list --format=freeze 2>/dev/null \
  | grep -iE '^(rerun-sdk|viser|numba|numpy|scipy|casadi|pymoo|dask|pyarrow|trimesh|matplotlib)==' | tr '\n' ' '
echo
"$venv/venv/bin/python" -m pytest -q "$@"
