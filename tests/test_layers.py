"""Import layers: the [tool.importlinter] contracts in pyproject.toml, and no import cycles among modules.

Every check runs in a subprocess whose working folder holds the packages: lint-imports puts its working folder
first on sys.path and grimp locates a root package with importlib.util.find_spec, which in this process would
return the already imported `solver` of the checkout. The negative tests run on a copy of solver/ and explorer/
in a temporary folder with one forbidden import added, and check that the copy is what got scanned.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROOTS = ("solver", "explorer")

LINT = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"

# Strongly connected components (Tarjan) of the module import graph of solver and explorer, imports inside
# functions included (grimp records every import statement); printed as JSON with each edge's line numbers.
CYCLES = r'''
import importlib.util, json, os, sys
sys.path.insert(0, os.getcwd())
import grimp

roots = ("solver", "explorer")
origins = {r: importlib.util.find_spec(r).origin for r in roots}
g = grimp.build_graph(*roots)
mods = {m for m in g.modules if m.split(".")[0] in roots}
succ = {m: sorted(g.find_modules_directly_imported_by(m) & mods) for m in mods}
index, low, stack, on, comps = {}, {}, [], set(), []

def strong(v):
    index[v] = low[v] = len(index)
    stack.append(v)
    on.add(v)
    for w in succ[v]:
        if w not in index:
            strong(w)
            low[v] = min(low[v], low[w])
        elif w in on:
            low[v] = min(low[v], index[w])
    if low[v] == index[v]:
        comp = []
        while True:
            w = stack.pop()
            on.discard(w)
            comp.append(w)
            if w == v:
                break
        if len(comp) > 1 or v in succ[v]:
            comps.append(sorted(comp))

sys.setrecursionlimit(10000)
for m in sorted(mods):
    if m not in index:
        strong(m)
cycles = []
for comp in comps:
    edges = []
    for a in comp:
        for b in succ[a]:
            if b in comp:
                lines = sorted(d["line_number"] for d in g.get_import_details(importer=a, imported=b))
                edges.append(f"{a} -> {b} (l.{', l.'.join(map(str, lines))})")
    cycles.append({"modules": comp, "imports": edges})
print(json.dumps({"origins": origins, "cycles": cycles}))
'''


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONSAFEPATH")}
    env.update(COLUMNS="1000", NO_COLOR="1", TERM="dumb")   # one line per contract, no colour codes
    return env


def lint(cwd: Path) -> tuple[int, dict[str, str], str]:
    """lint-imports on the pyproject.toml in cwd: (exit code, {contract name: KEPT/BROKEN}, output)."""
    r = subprocess.run([sys.executable, "-c", LINT, "--no-cache", "--no-logo"], cwd=cwd, env=_env(),
                       capture_output=True, text=True, timeout=300)
    out = r.stdout + r.stderr
    status = dict(re.findall(r"^(\S.*?) (KEPT|BROKEN)$", r.stdout, flags=re.M))
    return r.returncode, status, out


def cycles(cwd: Path) -> dict:
    r = subprocess.run([sys.executable, "-c", CYCLES], cwd=cwd, env=_env(), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def contract_names() -> dict[str, str]:
    """{contract id: contract name} from pyproject.toml."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
    return {c["id"]: c["name"] for c in cfg["contracts"]}


def test_contracts_are_configured():
    names = contract_names()
    assert set(names) == {"solver-headless", "top-layers", "solver-layers", "solver-api-on-top",
                          "no-sibling-cycles"}


def test_current_tree_keeps_every_contract():
    code, status, out = lint(REPO)
    assert set(status) == set(contract_names().values()), out
    broken = sorted(name for name, s in status.items() if s != "KEPT")
    assert code == 0 and not broken, f"broken contracts: {broken}\n{out}"


def test_current_tree_has_no_import_cycles():
    got = cycles(REPO)
    for root, origin in got["origins"].items():
        assert Path(origin).resolve().is_relative_to(REPO / root), (root, origin)
    assert not got["cycles"], "import cycles:\n" + "\n".join(
        "  " + "; ".join(c["imports"]) for c in got["cycles"])


# (case, file, text appended to it, contract ids broken, text the lint report must hold, the added import as
# "importer -> imported", whether it closes an import cycle)
CASES = [
    ("solver-imports-explorer", "solver/model/physics.py", "import explorer\n",
     {"solver-headless", "top-layers"}, "solver is not allowed to import explorer", "solver.model.physics -> explorer",
     False),
    ("solver-imports-viser", "solver/network/solve.py", "def _show():\n    import viser\n",
     {"solver-headless"}, "solver is not allowed to import viser", "solver.network.solve -> viser", False),
    ("baselines-imports-network", "solver/baselines/common.py", "from solver.network import sweep\n",
     {"solver-layers"}, "solver.baselines is not allowed to import solver.network",
     "solver.baselines.common -> solver.network.sweep", False),
    # acyclic_siblings does not see this cycle (the package root is no sibling); the grimp check does.
    ("model-imports-api", "solver/model/trajectory.py", "def _api():\n    from solver import solve\n",
     {"solver-api-on-top", "solver-layers"}, "solver.model.trajectory is not allowed to import solver",
     "solver.model.trajectory -> solver", True),
    ("cycle-in-model", "solver/model/schema.py", "def _late():\n    from . import physics\n",
     {"no-sibling-cycles"}, "No cycles are allowed in solver.model", "solver.model.schema -> solver.model.physics",
     True),
    # as explorer/app.py and explorer/report.py had it before explorer/problem_args.py
    ("cycle-in-explorer", "explorer/report.py", "def _late():\n    from .cli import main\n",
     {"no-sibling-cycles"}, "No cycles are allowed in explorer", "explorer.report -> explorer.cli", True),
]


@pytest.mark.parametrize("case, rel, added, broken, reported, edge, closes_cycle", CASES, ids=[c[0] for c in CASES])
def test_contracts_catch_a_forbidden_import(tmp_path, case, rel, added, broken, reported, edge, closes_cycle):
    for root in ROOTS:
        shutil.copytree(REPO / root, tmp_path / root, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / rel
    target.write_text(target.read_text() + f"\n\n# added by tests/test_layers.py: {case}\n{added}")
    line = max(i for i, text in enumerate(target.read_text().splitlines(), 1) if "import" in text)
    at = f"{edge} (l.{line})"    # the added line exists only in the copy

    got = cycles(tmp_path)
    for root, origin in got["origins"].items():   # the copy is what was scanned, not the checkout
        assert Path(origin).resolve().is_relative_to(tmp_path.resolve() / root), (root, origin)
    if closes_cycle:
        assert any(at in c["imports"] for c in got["cycles"]), got["cycles"]
    else:
        assert not got["cycles"], got["cycles"]

    code, status, out = lint(tmp_path)
    names = contract_names()
    assert set(status) == set(names.values()), out
    got_broken = {cid for cid, name in names.items() if status[name] == "BROKEN"}
    assert code != 0 and got_broken == broken, out
    assert reported in out, out
    if not broken <= {"no-sibling-cycles"}:   # acyclic_siblings names packages, not lines
        assert at in out, out
