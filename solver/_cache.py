"""Keep numba's on-disk cache consistent with the kernel sources.

numba invalidates a cached function only when the file that defines it changes, but
``_event.integrate`` inlines functions from ``_model`` and constants from ``_layout`` and
``_params``: after an edit of those alone, the stale machine code would be loaded.  So at
import the solver hashes all of its kernel sources and, when the hash differs from the one
stamped beside the cache, removes the cache files first.  The driver imports the solver
before any worker starts (pipeline.execute), so workers find the cache already settled.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_KERNEL_SOURCES = ("_event.py", "_layout.py", "_model.py", "_paper.py", "_params.py")


def _cache_dir() -> Path:
    override = os.environ.get("NUMBA_CACHE_DIR")
    if override:  # numba mirrors the package's absolute path below the override
        return Path(override) / str(_HERE).lstrip(os.sep)
    return _HERE / "__pycache__"


def source_digest() -> str:
    """SHA-256 of the kernel sources: what a stored result was computed with."""
    return hashlib.sha256(b"".join((_HERE / f).read_bytes() for f in _KERNEL_SOURCES)).hexdigest()


def invalidate_if_stale() -> None:
    stamp_text = source_digest()
    cache = _cache_dir()
    stamp = cache / "solver-kernels.sha256"
    try:
        if stamp.read_text() == stamp_text:
            return
    except OSError:
        pass
    try:
        for f in cache.glob("*.nb[ic]"):
            f.unlink(missing_ok=True)
        cache.mkdir(parents=True, exist_ok=True)
        stamp.write_text(stamp_text)
    except OSError:  # a read-only install: numba will not write a cache there either
        pass
