"""numba's on-disk cache for the kernels, keyed on the solver's sources, so that a stale
kernel is never loaded.

numba keys a cached function on the file that defines it alone, but ``_event.integrate``
inlines ``_model`` and reads constants of ``_layout`` and ``_output``: after an edit of
those only, numba would load the old machine code.  So every kernel is decorated by
``kernel`` (``numba.njit`` without a cache), and ``enable``, which the facade calls before
the first kernel call, gives each its cache in a directory named after a digest of the
solver's computing modules (``syntax_digest``: their syntax trees without docstrings,
comments or layout, so an edit that cannot change a kernel keeps its cache, and numba
itself recompiles a kernel whose own file changed).  The digest is taken once, when the
solver is imported (``digest()``): the
code in memory is what gets compiled and cached, so a source edited after the import must
not name the cache (nor the code version a cube records).  An edited solver looks in a new
directory and compiles afresh; nothing is ever deleted (an old directory is left to whoever
owns it).  ``import solver`` reads its own sources for the digest and writes no file: the
directory is chosen, created and probed at the first call.

The directory, tried in numba's own order of locations (the first writable one wins):

1. ``$NUMBA_CACHE_DIR/solver-<digest>`` when NUMBA_CACHE_DIR (``numba.config.CACHE_DIR``)
   is set, as is usual on clusters;
2. ``solver/__pycache__/numba-<digest>`` beside the sources (numba's in-tree location);
3. ``<per-user cache>/numba/solver-<digest>`` (numba's fallback for a read-only install).

With none writable the kernels compile in every process, uncached, as numba does then.

How: while ``enable`` calls each dispatcher's ``enable_caching()`` (what ``cache=True``
does at decoration), ``numba.config.CACHE_DIR`` names the chosen directory, so numba's
``UserProvidedCacheLocator`` places the cache there; the previous value is restored at
once, so other code in the process caches where it did.  (For that moment the setting is
process-wide: a thread decorating its own ``cache=True`` function at the same instant would
cache in the solver's directory.  numba offers no per-function cache location.)  Each dispatcher's
``stats.cache_path`` is then checked to lie inside the chosen directory; one that does not
(a locator list overridden by NUMBA_CACHE_LOCATOR_CLASSES, say) gets no cache at all,
never an unkeyed one.  Checked on numba 0.68.1; the only internal used is that last reset
(``Dispatcher._cache = NullCache()``, what the dispatcher starts with).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
import sys
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numba
from numba import njit

_HERE = Path(__file__).resolve().parent
_KERNELS: list = []  # every dispatcher made by ``kernel``, in decoration order
_LOCK = threading.Lock()
_UNSET = object()
_chosen: object = _UNSET  # the cache directory (Path), None (uncached), or _UNSET


def kernel(**options):
    """``numba.njit(**options)`` whose cache ``enable`` places; use it instead of
    ``@njit(cache=True, ...)`` for every function of the solver's kernels.  Division by
    zero follows IEEE 754, as NumPy's does (``error_model="numpy"``): the result is inf or
    NaN, which the integrators turn into the run's status (NONFINITE), where Python's model
    would raise ZeroDivisionError out of a whole batch; it also leaves the check out of
    every division (a run took 14% less time, docs/SOLVER.md)."""
    if "cache" in options:
        raise TypeError("`kernel` places the cache itself; do not pass `cache`")
    options.setdefault("error_model", "numpy")

    def decorate(fn):
        disp = njit(**options)(fn)
        _KERNELS.append(disp)
        return disp

    return decorate


class _Normalise(ast.NodeTransformer):
    """Drop what cannot change a value: docstrings and imports (comments and layout are
    not in the syntax tree at all)."""

    def _body(self, node: ast.AST) -> ast.AST:
        self.generic_visit(node)
        body = node.body  # type: ignore[attr-defined]
        if (
            body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            body = body[1:]
        node.body = body or [ast.Pass()]  # type: ignore[attr-defined]
        return node

    visit_Module = visit_ClassDef = visit_FunctionDef = visit_AsyncFunctionDef = _body

    def visit_Import(self, node: ast.AST) -> None:
        return None

    visit_ImportFrom = visit_Import


def _entries(tree: ast.Module) -> Iterator[tuple[str, str]]:
    """(name, normalised syntax) of each top-level statement: a definition under its
    name, an assignment under its targets, anything else under its own text."""
    for node in _Normalise().visit(tree).body:
        if isinstance(node, ast.Pass):
            continue
        text = ast.dump(node)  # no line numbers: layout is not in it
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            yield node.name, text
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            yield ", ".join(ast.unparse(t) for t in targets), text
        else:
            yield "", text


def syntax_digest(sources: Iterable[Path | bytes]) -> str:
    """SHA-256 (hex) of the code in ``sources`` (files, or their bytes) as normalised syntax
    trees: every top-level definition and statement, keyed by its name, without
    docstrings, comments, layout or imports, and in no order of files or definitions.  So a
    docstring edit, a comment, a reformatting or moving a definition from one of the files
    to another keeps it; a changed constant, expression or signature changes it.

    Parsing takes a tenth of a second or two in every process that asks (every run and
    every worker), so the digest of a set of sources is kept in a small file named after
    the SHA-256 of their bytes, of this module and of the Python version (``_memos``): the
    same three always give the same digest, so a kept one is never stale."""
    blobs = [src if isinstance(src, bytes) else Path(src).read_bytes() for src in sources]
    # the digest is a function of the bytes, of this module (its normaliser) and of the
    # interpreter's syntax trees: the memo's name is of all three
    key = b"".join(sorted(hashlib.sha256(b).digest() for b in blobs)) + _NORMALISER
    raw = hashlib.sha256(key).hexdigest()
    places = _memos(raw)
    for memo in places:
        try:
            kept = memo.read_text().strip()
        except OSError:
            continue
        if len(kept) == 64 and all(c in "0123456789abcdef" for c in kept):
            return kept
    entries = sorted(e for blob in blobs for e in _entries(ast.parse(blob)))
    digest = hashlib.sha256()
    for name, text in entries:
        digest.update(name.encode() + b"\0" + text.encode() + b"\0")
    out = digest.hexdigest()
    for memo in places:  # the first place that takes it; atomically, a reader sees all or none
        try:
            memo.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=memo.parent, prefix=".digest-")
            with os.fdopen(fd, "w") as f:
                f.write(out)
            os.chmod(tmp, 0o644)  # readable by whoever shares the cache directory
            os.replace(tmp, memo)
            break
        except OSError:
            continue
    return out


# What else a syntax digest depends on: this module's own code (the normaliser) and the
# Python version (``ast.dump`` differs between versions)
_NORMALISER = hashlib.sha256(
    Path(__file__).read_bytes() + repr(tuple(sys.version_info[:2])).encode()
).digest()


def _memos(raw: str) -> list[Path]:
    """Where the syntax digest of the sources whose bytes hash to ``raw`` may be kept: the
    kernels' cache locations, in their order (NUMBA_CACHE_DIR, beside the sources, the
    per-user cache)."""
    out = [Path(numba.config.CACHE_DIR)] if numba.config.CACHE_DIR else []
    out.append(_HERE / "__pycache__")
    try:
        out.append(_user_cache_dir())
    except Exception:  # noqa: BLE001 - no home directory
        pass
    return [p / "syntax-digests" / raw for p in out]


# The modules whose code the kernels run, or which decide a run's inputs and outputs: every
# module of the package but the SciPy oracle (reference) and the dimensionless form built
# on it (nondim), which no run calls.
NOT_COMPUTING = ("reference.py", "nondim.py")


def computing_sources() -> list[Path]:
    return [p for p in sorted(_HERE.glob("*.py")) if p.name not in NOT_COMPUTING]


def source_digest() -> str:
    """The syntax digest of the solver's computing modules as they are on disk now.  What
    the code in memory was built from is ``digest()``."""
    return syntax_digest(computing_sources())


# The sources as the solver is imported (this module is the first of its kernel modules to
# load, and the whole import takes milliseconds): the code in memory is what they say, and
# their digest keys the cache and the code version.  Read now (a millisecond), digested at
# the first need (tens of milliseconds).
_SOURCES = tuple(p.read_bytes() for p in computing_sources())


@functools.cache
def digest() -> str:
    """The syntax digest of the solver's computing modules as they were imported."""
    return syntax_digest(_SOURCES)


def _user_cache_dir() -> Path:
    try:  # where numba's own per-user fallback lives
        from numba.misc.appdirs import AppDirs

        return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)
    except Exception:  # noqa: BLE001 - a numba without it: the XDG default
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return Path(base) / "numba"


def candidates(
    digest: str, cache_dir: str = "", package_dir: Path = _HERE, user_dir: Path | None = None
) -> Iterator[Path]:
    """The keyed directories to try, in order (see the module docstring)."""
    key = digest[:16]
    if cache_dir:
        yield Path(cache_dir) / f"solver-{key}"
    yield package_dir / "__pycache__" / f"numba-{key}"
    yield (_user_cache_dir() if user_dir is None else user_dir) / f"solver-{key}"


def usable(path: Path) -> bool:
    """Whether ``path`` can be created and written, tested as numba tests its own cache
    directories (``_CacheLocator.ensure_cache_path``)."""
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def choose(paths: Iterable[Path], usable: Callable[[Path], bool] = usable) -> Path | None:
    """The first usable of ``paths``, or None."""
    return next((p for p in paths if usable(p)), None)


def enable() -> Path | None:
    """Give every kernel its cache in the keyed directory, once per process; return that
    directory, or None if no location is writable (the kernels then compile uncached)."""
    global _chosen
    if _chosen is not _UNSET:
        return _chosen  # type: ignore[return-value]
    with _LOCK:
        if _chosen is _UNSET:
            _chosen = _place(_KERNELS)
    return _chosen  # type: ignore[return-value]


def _place(kernels: list) -> Path | None:
    config = numba.config
    if getattr(config, "CACHE_LOCATOR_CLASSES", ""):
        return None  # numba would not ask UserProvidedCacheLocator first
    root = choose(candidates(digest(), config.CACHE_DIR or ""))
    if root is None:
        return None
    saved = config.CACHE_DIR
    config.CACHE_DIR = str(root)
    try:
        for disp in kernels:
            if hasattr(disp, "enable_caching"):  # not with NUMBA_DISABLE_JIT
                disp.enable_caching()
    finally:
        config.CACHE_DIR = saved
    for disp in kernels:
        if hasattr(disp, "enable_caching") and not _inside(disp.stats.cache_path, root):
            from numba.core.caching import NullCache

            disp._cache = NullCache()  # never an unkeyed location
    return root


def _inside(path: str | None, root: Path) -> bool:
    if not path:
        return False
    try:
        Path(path).resolve().relative_to(root.resolve())
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class CacheUse:
    """What this process's kernels did with the cache so far: its directory (None:
    uncached), and how many specialisations were compiled here (cache misses, or every
    compile when uncached) and how many were loaded from it."""

    directory: str | None
    compiled: int
    loaded: int


def use() -> CacheUse:
    """This process's ``CacheUse`` (``solver.kernel_cache()``); the directory is chosen
    now if no kernel has been called yet (``enable``: nothing is compiled)."""
    root = enable()
    compiled = loaded = 0
    for disp in _KERNELS:
        stats = getattr(disp, "stats", None)
        if stats is None:  # NUMBA_DISABLE_JIT: nothing is compiled
            continue
        hits, misses = sum(stats.cache_hits.values()), sum(stats.cache_misses.values())
        loaded += hits
        compiled += misses if root is not None else len(disp.overloads)
    return CacheUse(None if root is None else str(root), compiled, loaded)
