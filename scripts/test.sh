#!/usr/bin/env bash
# Set up and run the whole test suite (the README's test command).
set -euo pipefail
cd "$(dirname "$0")/.."
export RERUN_ANALYTICS=0
if ! command -v chromium >/dev/null 2>&1; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
python -m pip install -q -e ".[test]"
python -m pytest -q "$@"
