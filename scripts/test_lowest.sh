#!/usr/bin/env bash
# The whole test suite against the lowest versions pyproject.toml allows for each direct dependency, in a fresh
# virtual environment: run it before lowering a floor or when a range changes. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/_venv.sh
test_setup lowest
"$PYTHON" -m venv "$venv/venv"
"$venv/venv/bin/python" -m pip install -qq --disable-pip-version-check uv
"$venv/venv/bin/uv" pip compile pyproject.toml --extra test --resolution lowest-direct --quiet -o "$venv/lowest.txt" \
  --python "$venv/venv/bin/python"
"$venv/venv/bin/uv" pip install --quiet --python "$venv/venv/bin/python" -r "$venv/lowest.txt"
"$venv/venv/bin/uv" pip install --quiet --python "$venv/venv/bin/python" --no-deps -e .
print_versions "$venv/venv/bin/python"
"$venv/venv/bin/python" -m pytest -q "$@"
