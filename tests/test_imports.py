"""What a process loads: `import solver` and the command line's solve import only what their answer needs.

Each check runs in a fresh interpreter started in the checkout (this one has long imported everything the other
tests use) and reads its sys.modules at the end.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Optional or heavy packages a solve without certification never uses: the collocation (casadi), the GA
#: (pymoo), the studies (dask, pyarrow, matplotlib), the recording and the explorer (rerun, viser, trimesh).
HEAVY = ("casadi", "pymoo", "dask", "matplotlib", "rerun", "viser", "trimesh", "pyarrow")
#: scipy's parts the import alone does not need: the re-simulation (solve_ivp) and the margin polish
#: (scipy.optimize) import theirs when they run, and the atmosphere's PCHIP slopes are computed in numpy.
SCIPY_LATER = ("scipy.interpolate", "scipy.optimize", "scipy.integrate", "scipy.special", "scipy.linalg")
#: the networks a planar problem does not fly (solver.network.modes loads them for a problem that does)
OTHER_NETWORKS = ("solver.network.energy", "solver.network.modes.rotating", "solver.network.modes.kernels_rotating")

REPORT = "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))\n"


def _modules(code: str, timeout: float = 600.0) -> set[str]:
    res = subprocess.run([sys.executable, "-c", code + REPORT], cwd=REPO, capture_output=True, text=True,
                         timeout=timeout, env={**os.environ, "RERUN_ANALYTICS": "0"})
    assert res.returncode == 0, res.stderr[-2000:]
    return set(json.loads(res.stdout.strip().splitlines()[-1]))


def _loaded(modules: set[str], names) -> list[str]:
    """Those of names (packages: any of their submodules too) that were imported."""
    return sorted(n for n in names if n in modules or any(m.startswith(n + ".") for m in modules))


@pytest.mark.parametrize("code", ["import solver", "import explorer.cli"])
def test_the_import_loads_no_heavy_package_nor_scipy_parts_it_does_not_use(code):
    mods = _modules(code)
    assert _loaded(mods, HEAVY) == []
    assert _loaded(mods, SCIPY_LATER) == []
    assert _loaded(mods, OTHER_NETWORKS) == []


def test_a_solve_without_certification_loads_no_heavy_package():
    mods = _modules("import solver\n"
                    "sol = solver.solve(solver.default_problem(), certify=False)\n"
                    "assert sol.status == 'optimal', sol.message\n")
    assert _loaded(mods, HEAVY) == []
    assert _loaded(mods, ("scipy.interpolate",) + OTHER_NETWORKS) == []


def test_the_command_lines_solve_without_certification_loads_no_heavy_package(tmp_path):
    mods = _modules("from explorer.cli import main\n"
                    f"rc = main(['solve', '--no-certify', '--quiet', '--out', {str(tmp_path)!r}])\n"
                    "assert rc == 0, rc\n")
    assert _loaded(mods, HEAVY) == []
    assert _loaded(mods, ("scipy.interpolate",) + OTHER_NETWORKS) == []
    assert (tmp_path / "solution.json").is_file()
