#!/usr/bin/env bash
# The whole test suite against the newest versions pyproject.toml allows, in a fresh virtual environment: run
# it before raising an upper bound or refreshing requirements.lock (scripts/lock.sh). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/_venv.sh
test_setup latest
make_venv "$venv/venv" latest
print_versions "$venv/venv/bin/python"
"$venv/venv/bin/python" -m pytest -q "$@"
