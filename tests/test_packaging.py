"""The wheel, installed for real (not editable), runs from any folder: modules, data files and the console script.

The project is installed editable in the test environment (scripts/test.sh), and a setuptools editable finder
(`__editable___ascent_network_*_finder`, loaded from a .pth in the system site-packages) serves any
`solver.*`, `explorer.*` or `ascent_assets.*` submodule that the wheel lacks straight from the checkout.
A `--system-site-packages` venv sees that .pth too, so the venv gets a sitecustomize.py that drops those
finders (and any sys.path entry holding this project's packages), and records, at exit, the file of every
loaded module of the three packages: the test asserts each one lies in the venv's site-packages.
"""
from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

from explorer.cli import STATUS_EXIT

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("solver", "explorer", "ascent_assets")
ASSET_SUFFIXES = (".py", ".toml", ".csv", ".jpg")
# Left out of the copy that the wheel is built from: build leftovers (a stale build/lib would ship
# modules that no longer exist) and anything that is not source.
COPY_IGNORE = shutil.ignore_patterns(".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
                                     ".benchmarks", "out", "artifacts", ".venv", "*.pyc")

SITECUSTOMIZE = '''\
"""Written by tests/test_packaging.py: hide the checkout's editable install from this venv."""
import atexit, json, os, sys
from pathlib import Path

_PKGS = {pkgs!r}
for _f in list(sys.meta_path):
    _mod = sys.modules.get(getattr(_f, "__module__", ""))
    if _mod is not None and _mod.__name__.startswith("__editable__") and _PKGS & set(getattr(_mod, "MAPPING", {{}})):
        sys.meta_path.remove(_f)
sys.path[:] = [p for p in sys.path
               if not any((Path(p or ".") / name / "__init__.py").is_file() for name in _PKGS)
               or Path(p).resolve() == Path(__file__).resolve().parent]


def _record():
    out = os.environ.get("ASCENT_WHEEL_TRACE")
    if not out:
        return
    files = {{n: getattr(m, "__file__", None) for n, m in list(sys.modules.items())
             if n.split(".")[0] in _PKGS}}
    finders = [type(f).__name__ if not isinstance(f, type) else f.__name__ for f in sys.meta_path]
    Path(out).write_text(json.dumps({{"modules": files, "meta_path": finders, "sys_path": sys.path}}))


atexit.register(_record)
'''


def _can_build_without_isolation() -> bool:
    """The running environment meets pyproject's [build-system] requires and setuptools can make a wheel."""
    from packaging.requirements import Requirement
    requires = tomllib.loads((REPO / "pyproject.toml").read_text())["build-system"]["requires"]
    for text in requires:
        req = Requirement(text)
        try:
            have = importlib.metadata.version(req.name)
        except importlib.metadata.PackageNotFoundError:
            return False
        if not req.specifier.contains(have, prereleases=True):
            return False
    # setuptools < 70.1 needs the separate `wheel` package for bdist_wheel.
    return (importlib.util.find_spec("setuptools.command.bdist_wheel") is not None
            or importlib.util.find_spec("wheel") is not None)


def _clean_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "PYTHONSAFEPATH", "VIRTUAL_ENV",
                        "PYTHONNOUSERSITE")}
    env["RERUN_ANALYTICS"] = "0"
    env.update(extra)
    return env


def _run(cmd, cwd, timeout=600, **env) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], cwd=cwd, env=_clean_env(**env), capture_output=True, text=True,
                          timeout=timeout)


def _expected_files(src: Path) -> set[str]:
    """Wheel paths of every module of solver/ and explorer/ and every data file of assets/ in the source."""
    names = set()
    for pkg in ("solver", "explorer"):
        names |= {p.relative_to(src).as_posix() for p in (src / pkg).rglob("*.py")}
    names |= {"ascent_assets/" + p.relative_to(src / "assets").as_posix() for p in (src / "assets").rglob("*")
              if p.is_file() and p.suffix in ASSET_SUFFIXES}
    return names


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv, wheel path, source copy): the wheel built from a copy of the checkout, installed in a new venv."""
    root = tmp_path_factory.mktemp("packaging")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=COPY_IGNORE)
    wheels = root / "wheels"
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", wheels, src]
    if _can_build_without_isolation():
        cmd.insert(4, "--no-build-isolation")
    # Otherwise pip builds in an isolated environment with pyproject's build requirements, as the
    # editable install in scripts/test.sh does.
    r = _run(cmd, cwd=root)
    assert r.returncode == 0, r.stdout + r.stderr
    (wheel,) = wheels.glob("ascent_network-*.whl")

    env_dir = root / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=False, symlinks=True).create(env_dir)
    py = env_dir / "bin" / "python"
    # The system pip installs into the venv (the venv has none of its own; --with-pip would take seconds).
    r = _run([py, "-m", "pip", "install", "--no-deps", "--no-index", "--no-compile", wheel], cwd=root)
    assert r.returncode == 0, r.stdout + r.stderr
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], cwd=root).stdout.strip())
    assert (site / "solver" / "__init__.py").is_file(), f"the wheel did not install into {site}"
    (site / "sitecustomize.py").write_text(SITECUSTOMIZE.format(pkgs=set(PACKAGES)))
    # The dependencies come from the environment running the tests (a virtual environment of its own, whose
    # packages the base interpreter's "system site" lacks): its site-packages as a plain path, after the wheel's,
    # so its .pth files (the checkout's editable install among them) are not run.
    here = sysconfig.get_path("purelib")
    if Path(here).resolve() != site.resolve():
        (site / "zz_test_environment.pth").write_text(here + "\n")
    return env_dir, site, wheel, src


def _assert_from_wheel(trace: Path, site: Path) -> dict:
    """Every loaded solver/explorer/ascent_assets module came from the venv's site-packages."""
    rec = json.loads(trace.read_text())
    mods = rec["modules"]
    for name in ("solver", "explorer", "ascent_assets"):
        assert name in mods, f"{name} was not imported"
    outside = {n: f for n, f in mods.items() if f is None or not Path(f).resolve().is_relative_to(site.resolve())}
    assert not outside, f"modules not loaded from the installed wheel ({site}): {outside}"
    assert not any("Editable" in f for f in rec["meta_path"]), rec["meta_path"]
    assert not any(Path(p).resolve().is_relative_to(REPO) for p in rec["sys_path"] if p), rec["sys_path"]
    return mods


@pytest.mark.slow
def test_wheel_has_every_module_and_data_file(installed):
    _env, _site, wheel, src = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = _expected_files(src)
    # The layout the brief names, so an empty glob can't pass.
    for must in ("solver/__init__.py", "solver/model/resources.py", "solver/network/modes/dynamic.py",
                 "solver/baselines/common.py", "explorer/cli.py", "ascent_assets/vehicles/default.toml"):
        assert must in expected, must
    assert any(n.startswith("ascent_assets/aero/") and n.endswith(".csv") for n in expected)
    assert any(n.startswith("ascent_assets/atmosphere/") and n.endswith(".csv") for n in expected)
    assert any(n.startswith("ascent_assets/") and n.count("/") == 1 and n.endswith(".jpg") for n in expected)
    missing = sorted(expected - names)
    assert not missing, f"not in the wheel: {missing}"
    shipped = {n for n in names if n.split("/")[0] in ("solver", "explorer") and n.endswith(".py")}
    stale = sorted(shipped - expected)
    assert not stale, f"in the wheel but not in the checkout: {stale}"


@pytest.mark.slow
def test_installed_wheel_runs_outside_the_checkout(installed, tmp_path):
    env_dir, site, _wheel, _src = installed
    py = env_dir / "bin" / "python"
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    assert not cwd.resolve().is_relative_to(REPO)

    # The package, its baselines and its data, imported by the venv's python.
    trace = tmp_path / "import_trace.json"
    code = ("import json, solver, explorer, solver.baselines, solver.baselines.ga, solver.baselines.collocation, "
            "solver.baselines.fastsim\n"
            "from solver.baselines import run_ga, solve_collocation, within_target\n"
            "from solver.model import resources\n"
            "assert resources.DEFAULT_VEHICLE.is_file() and resources.EARTH_TEXTURE.is_file()\n"
            "p = solver.load_problem()\n"
            "print(json.dumps({'solver': solver.__file__, 'explorer': explorer.__file__,"
            " 'assets': str(resources.ASSETS), 'mode': p.options.mode}))\n")
    r = _run([py, "-c", code], cwd=cwd, ASCENT_WHEEL_TRACE=str(trace))
    assert r.returncode == 0, r.stdout + r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("solver", "explorer", "assets"):
        path = Path(got[key]).resolve()
        assert path.is_relative_to(site.resolve()), f"{key} from {path}, not from {site}"
        assert not path.is_relative_to(REPO), f"{key} from the checkout: {path}"
    _assert_from_wheel(trace, site)

    # The console script: a headless solve on a tiny dynamic grid (flags are the vehicle file's dotted keys).
    out = cwd / "OUT"
    trace = tmp_path / "cli_trace.json"
    r = _run([env_dir / "bin" / "ascent-network", "solve", "--dynamic.layers", "6", "--dynamic.gamma_bins", "16",
              "--dynamic.n_controls", "5", "--quiet", "--out", out], cwd=cwd, ASCENT_WHEEL_TRACE=str(trace))
    sol = json.loads((out / "solution.json").read_text())
    assert r.returncode == STATUS_EXIT[sol["status"]], f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    assert "status" in r.stdout, r.stdout
    mods = _assert_from_wheel(trace, site)
    assert "explorer.cli" in mods and "solver.network.modes.dynamic" in mods
