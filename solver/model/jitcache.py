"""Where Numba keeps the solver's compiled kernels: a folder keyed by the solver's own source.

Numba's cache checks the timestamp of the file that defines a kernel only, not of the files whose functions
it inlines: after an edit to physics.py, kernels_dynamic.py's cached machine code still has the old physics.
Keying the cache folder by a hash of every solver source makes any edit (or another installed version)
compile afresh.

The folder applies to the solver's own kernels only: `install()` adds a cache locator that answers for files
under solver/ and for nothing else, so numba.config.CACHE_DIR and the caching of the user's own kernels stay
as they were. NUMBA_CACHE_DIR, when set, wins (Numba's own locator then places our kernels too). Old keyed
folders are removed only by an explicit `prune()` (`ascent-network cache --prune`).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import time
from functools import lru_cache
from pathlib import Path

SOLVER_ROOT = Path(__file__).resolve().parents[1]
KERNEL_PACKAGES = ("model", "network", "baselines")   # the solver packages that define or inline kernels
CACHE_ROOT_ENV = "ASCENT_NUMBA_CACHE"   # optional parent folder of the keyed caches
STALE_DAYS = 30.0                       # prune(): a keyed folder unused this long is removed
KEY_LENGTH = 16                         # hex digits of a keyed folder's name


def source_key(root: Path = SOLVER_ROOT) -> str:
    """16 hex digits of a hash over the relative paths and bytes of the kernel packages' .py files."""
    h = hashlib.sha256()
    for p in sorted(q for pkg in KERNEL_PACKAGES for q in (root / pkg).rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:KEY_LENGTH]


def cache_root() -> Path:
    """The parent of the keyed folders: $ASCENT_NUMBA_CACHE, else $XDG_CACHE_HOME (~/.cache)/ascent-network/numba."""
    base = os.environ.get(CACHE_ROOT_ENV) or os.path.join(os.environ.get("XDG_CACHE_HOME") or
                                                          os.path.expanduser("~/.cache"), "ascent-network", "numba")
    return Path(base)


@lru_cache(maxsize=1)
def cache_dir() -> Path:
    """This source tree's keyed folder."""
    return cache_root() / source_key()


def prune(keep: Path | None = None, max_age_days: float = STALE_DAYS) -> list[Path]:
    """Remove the keyed folders beside `keep` (default: this tree's) untouched for max_age_days; returns them."""
    keep = cache_dir() if keep is None else keep
    cutoff = time.time() - max_age_days * 86400.0
    removed = []
    try:
        for d in keep.parent.iterdir():
            if d != keep and d.is_dir() and len(d.name) == KEY_LENGTH and d.stat().st_mtime < cutoff:
                shutil.rmtree(d, ignore_errors=True)
                removed.append(d)
    except OSError:   # a missing or read-only cache root: nothing to prune
        pass
    return removed


@lru_cache(maxsize=1)
def _mark_in_use() -> None:
    """Touch this tree's folder once a process, so prune() sees it in use."""
    try:
        os.utime(cache_dir())
    except OSError:   # not created yet, or read-only
        pass


def _under_solver(py_file: str) -> bool:
    try:
        rel = Path(py_file).resolve().relative_to(SOLVER_ROOT)
    except ValueError:
        return False
    return rel.parts[0] in KERNEL_PACKAGES


def install() -> None:
    """Register the solver's cache locator with Numba (once). Call before any kernel is defined."""
    from numba.core import caching, config
    # Numba 0.60 names the classes with a leading underscore; later releases without.
    base = getattr(caching, "UserProvidedCacheLocator", None) or caching._UserProvidedCacheLocator

    class SolverCacheLocator(base):
        """Numba's user-directory locator, pointed at cache_dir(), for the solver's own files only."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(cache_dir(), self.get_suitable_cache_subpath(py_file))

        @classmethod
        def from_function(cls, py_func, py_file):
            if config.CACHE_DIR or not _under_solver(py_file):
                return None
            self = super(base, cls).from_function(py_func, py_file)
            if self is not None:
                _mark_in_use()
            return self

    classes = caching.CacheImpl._locator_classes
    if not any(c.__name__ == SolverCacheLocator.__name__ for c in classes):
        classes.insert(0, SolverCacheLocator)
