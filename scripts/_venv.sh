# Shared by the setup scripts (sourced, not run): make_venv DIR [lock|latest] creates a virtual environment in
# DIR and installs the project with its test extra, either exactly the versions of requirements.lock or the
# newest versions pyproject.toml allows.
PYTHON=${PYTHON:-python3}

make_venv() {
  local dir=$1 how=$2
  "$PYTHON" -m venv "$dir"
  "$dir/bin/python" -m pip install -qq --disable-pip-version-check --upgrade pip
  if [ "$how" = lock ]; then
    "$dir/bin/python" -m pip install -qq --disable-pip-version-check -r requirements.lock
    "$dir/bin/python" -m pip install -qq --disable-pip-version-check --no-deps -e .
  else
    "$dir/bin/python" -m pip install -qq --disable-pip-version-check --upgrade --upgrade-strategy eager -e ".[test]"
  fi
  "$dir/bin/python" -m pip check >/dev/null
}

need_chromium() {
  if ! command -v chromium >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  fi
}

# test_setup PREFIX: what every test script needs first (Rerun analytics off, Debian's chromium), and a new
# temporary folder in $venv for its environment, removed on exit unless KEEP_VENV=1.
test_setup() {
  export RERUN_ANALYTICS=0
  need_chromium
  venv=$(mktemp -d "${TMPDIR:-/tmp}/ascent-$1-XXXXXX")
  if [ "${KEEP_VENV:-0}" = 1 ]; then echo "test environment: $venv/venv"; else trap 'rm -rf "$venv"' EXIT; fi
}

# print_versions PYTHON: the installed versions of the packages whose releases have mattered.
print_versions() {
  "$1" -m pip list --format=freeze 2>/dev/null \
    | grep -iE '^(rerun-sdk|viser|numba|numpy|scipy|casadi|pymoo|dask|pyarrow|trimesh|matplotlib)==' | tr '\n' ' '
  echo
}
