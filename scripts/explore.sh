#!/usr/bin/env bash
# Set up and open the explorer on the default problem (the README's first command): creates .venv with exactly
# the versions of requirements.lock (again whenever the lock changes), then serves http://127.0.0.1:8080 and
# prints its URL. Extra arguments go to the explorer (`--port 0`, `--vehicle FILE`, ...).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/_venv.sh
stamp=$(sha256sum requirements.lock pyproject.toml | sha256sum | cut -c1-16)
if [ "$(cat .venv/.lock-stamp 2>/dev/null)" != "$stamp" ]; then
  echo "setting up .venv from requirements.lock (once; the first solve then compiles the kernels, about a minute)"
  rm -rf .venv
  make_venv .venv lock
  echo "$stamp" > .venv/.lock-stamp
fi
exec .venv/bin/python launch.py explore "$@"
