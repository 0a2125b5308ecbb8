#!/usr/bin/env bash
# Regenerate requirements.lock, the tested set of every dependency (with the test extra), from pyproject.toml's
# ranges. Run it when a range changes or to take newer releases, then run scripts/test.sh on the result.
set -euo pipefail
cd "$(dirname "$0")/.."
tools=$(mktemp -d)
trap 'rm -rf "$tools"' EXIT
"${PYTHON:-python3}" -m venv "$tools/venv"
"$tools/venv/bin/python" -m pip install -q uv 2>/dev/null
{
  echo "# The tested versions of every dependency, test extra included; scripts/test.sh and scripts/explore.sh"
  echo "# install exactly these. Regenerate with scripts/lock.sh (uv pip compile over pyproject.toml's ranges);"
  echo "# CI tests the CPython 3.11 pins."
  "$tools/venv/bin/uv" pip compile pyproject.toml --extra test --universal --python-version 3.11 \
    --no-header --annotation-style line --quiet -o "$tools/lock.txt"
  cat "$tools/lock.txt"
} > requirements.lock
echo "wrote requirements.lock ($(grep -c '==' requirements.lock) pins)"
