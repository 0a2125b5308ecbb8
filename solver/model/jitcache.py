"""Where Numba keeps the solver's compiled kernels: a folder keyed by the solver's own source.

Numba's cache checks the timestamp of the file that defines a kernel only, not of the files whose functions
it inlines: after an edit to physics.py, kernels_dynamic.py's cached machine code still has the old physics.
Keying the cache folder by a hash of every solver source makes any edit (or another installed version)
compile afresh. NUMBA_CACHE_DIR, when set, wins.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

SOLVER_ROOT = Path(__file__).resolve().parents[1]
KERNEL_PACKAGES = ("model", "network", "baselines")   # the solver packages that define or inline kernels
CACHE_ROOT_ENV = "ASCENT_NUMBA_CACHE"   # optional parent folder of the keyed caches
STALE_DAYS = 30.0                       # a keyed folder unused this long is removed


def source_key(root: Path = SOLVER_ROOT) -> str:
    """16 hex digits of a hash over the relative paths and bytes of the kernel packages' .py files."""
    h = hashlib.sha256()
    for p in sorted(q for pkg in KERNEL_PACKAGES for q in (root / pkg).rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    base = os.environ.get(CACHE_ROOT_ENV) or os.path.join(os.environ.get("XDG_CACHE_HOME") or
                                                          os.path.expanduser("~/.cache"), "ascent-network", "numba")
    return Path(base) / source_key()


def prune(keep: Path, max_age_days: float = STALE_DAYS) -> None:
    """Remove the other keyed folders beside `keep` untouched for max_age_days (older versions' kernels)."""
    import shutil
    import time
    cutoff = time.time() - max_age_days * 86400.0
    try:
        for d in keep.parent.iterdir():
            if d != keep and d.is_dir() and len(d.name) == 16 and d.stat().st_mtime < cutoff:
                shutil.rmtree(d, ignore_errors=True)
    except OSError:   # a missing or read-only cache root: nothing to prune
        pass


def configure() -> None:
    """Point Numba's cache at cache_dir(), unless NUMBA_CACHE_DIR is set. Call before any kernel is defined."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    from numba.core import config
    d = cache_dir()
    config.CACHE_DIR = str(d)
    if d.is_dir():
        os.utime(d)   # in use: not stale
    prune(d)
