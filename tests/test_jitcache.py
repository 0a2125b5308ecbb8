"""The Numba cache folder is keyed by the solver's kernel sources (solver.model.jitcache)."""
import os
import subprocess
import sys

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


def test_numba_uses_the_keyed_folder(tmp_path):
    env = dict(os.environ, ASCENT_NUMBA_CACHE=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)
    code = ("import solver.model.constants; from numba.core import config; from solver.model import jitcache; "
            "print(config.CACHE_DIR); print(jitcache.cache_dir())")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    used, expected = out.split()
    assert used == expected and used.startswith(str(tmp_path))


def test_numba_cache_dir_set_by_the_user_wins(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "mine"))
    code = "import solver.model.constants; from numba.core import config; print(config.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(tmp_path / "mine")


def test_prune_removes_only_stale_keyed_folders(tmp_path):
    keep, old, fresh, other = (tmp_path / n for n in ("a" * 16, "b" * 16, "c" * 16, "notes"))
    for d in (keep, old, fresh, other):
        d.mkdir()
    os.utime(old, (0, 0))
    os.utime(other, (0, 0))
    jitcache.prune(keep)
    assert keep.is_dir() and fresh.is_dir() and other.is_dir() and not old.exists()
