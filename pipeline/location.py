"""Where a cube is: a path on this machine, or a URL of another filesystem (an object
store, ``memory://``).  The one place that tells the two apart; every decision between
them (a lock file or a lease, a listing by ``os.walk`` or by the filesystem, a report
beside the store or in the working directory) asks ``is_local``.  No imports beyond the
standard library, so that every layer may use it.
"""

from __future__ import annotations

import os


def is_local(url: str) -> bool:
    """Whether ``url`` names a path on this machine: a plain path or a ``file://`` URL."""
    return "://" not in url or url.startswith("file://")


def normalize(url: str) -> str:
    """A local path or ``file://`` URL becomes an absolute plain path (Zarr's local store
    creates its directories, fsspec's local filesystem would not; and workers elsewhere
    must not resolve it against their own working directory).  Other URLs pass."""
    if url.startswith("file://"):
        url = url[len("file://") :]
    if not is_local(url):
        return url
    return os.path.abspath(os.path.expanduser(url))
