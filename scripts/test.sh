#!/usr/bin/env bash
# Set up and run the whole test suite (the README's test command; .ci/run calls it): a fresh virtual environment
# with exactly the versions of requirements.lock, Debian's chromium for the browser tests, then pytest.
# Extra arguments go to pytest. KEEP_VENV=1 keeps the environment and prints where it is.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/_venv.sh
test_setup test
make_venv "$venv/venv" lock
"$venv/venv/bin/python" -m pytest -q "$@"
