"""The Numba cache folder is keyed by the solver's kernel sources, and applies to the solver's kernels only."""
import os
import subprocess
import sys
import textwrap

from solver.model import jitcache


def _tree(tmp_path):
    for pkg in jitcache.KERNEL_PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "k.py").write_text(f"# {pkg}\n")
    return tmp_path


def test_key_changes_with_any_kernel_source(tmp_path):
    root = _tree(tmp_path)
    k0 = jitcache.source_key(root)
    assert jitcache.source_key(root) == k0
    (root / "model" / "k.py").write_text("# model, edited\n")
    k1 = jitcache.source_key(root)
    assert k1 != k0
    (root / "study").mkdir()
    (root / "study" / "s.py").write_text("x = 1\n")   # no kernels there: the key stays
    assert jitcache.source_key(root) == k1


def _run(code, env, cwd):
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, cwd=cwd, capture_output=True,
                          text=True, check=True).stdout


def test_importing_solver_leaves_numba_cache_dir_and_the_users_kernels_alone(tmp_path):
    """A user's own cached kernel goes where Numba puts it without us (its __pycache__); ours go to the keyed
    folder; numba.config.CACHE_DIR is what it was before the import."""
    env = dict(os.environ, ASCENT_NUMBA_CACHE=str(tmp_path / "ours"))
    env.pop("NUMBA_CACHE_DIR", None)
    user = tmp_path / "user"
    user.mkdir()
    (user / "mykernels.py").write_text("import numba\n@numba.njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    out = _run(f"""
        import sys; sys.path.insert(0, {str(user)!r})
        from numba.core import config
        before = config.CACHE_DIR
        import solver
        from solver.model import jitcache
        import numpy as np; from solver.model.physics import _bracket
        print(repr(before), repr(config.CACHE_DIR))
        import mykernels
        assert mykernels.twice(3) == 6
        _bracket(0.5, np.arange(3.0))
        print(jitcache.cache_dir())
        """, env, tmp_path).split("\n")
    before, after = out[0].split()
    assert before == after == "''"
    ours = out[1]
    assert ours.startswith(str(tmp_path / "ours"))
    assert any(p.suffix == ".nbi" for p in (user / "__pycache__").iterdir())          # the user's kernel: its own place
    assert not any("mykernels" in p.name for p in (tmp_path / "ours").rglob("*"))     # and never in ours
    assert any(p.suffix == ".nbi" for p in (tmp_path / "ours").rglob("*"))            # ours: the keyed folder


def test_numba_cache_dir_set_by_the_user_wins(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "mine"), ASCENT_NUMBA_CACHE=str(tmp_path / "ours"))
    out = _run("""
        import solver; from numba.core import config; import numpy as np; from solver.model.physics import _bracket
        _bracket(0.5, np.arange(3.0)); print(config.CACHE_DIR)
        """, env, tmp_path)
    assert out.strip() == str(tmp_path / "mine")
    assert any(p.suffix == ".nbi" for p in (tmp_path / "mine").rglob("*"))
    assert not (tmp_path / "ours").exists()


def test_import_prunes_nothing(tmp_path):
    old = tmp_path / ("b" * jitcache.KEY_LENGTH)
    old.mkdir()
    os.utime(old, (0, 0))
    env = dict(os.environ, ASCENT_NUMBA_CACHE=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)
    _run("import solver; import numpy as np; from solver.model.physics import _bracket; _bracket(0.5, np.arange(3.0))", env, tmp_path)
    assert old.is_dir()


def test_prune_removes_only_stale_keyed_folders(tmp_path):
    keep, old, fresh, other = (tmp_path / n for n in ("a" * 16, "b" * 16, "c" * 16, "notes"))
    for d in (keep, old, fresh, other):
        d.mkdir()
    os.utime(old, (0, 0))
    os.utime(other, (0, 0))
    assert jitcache.prune(keep) == [old]
    assert keep.is_dir() and fresh.is_dir() and other.is_dir() and not old.exists()
