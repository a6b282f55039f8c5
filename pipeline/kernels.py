"""The solver's kernels ready before the first task: compiled, or loaded from numba's cache,
in this process or ahead of it in a process of its own (``compile_ahead``, so that the
compile overlaps the cluster's start), with a line when a compile took a while or when
workers compiled them again because they do not see the driver's cache.  None of it
decides a value: the code version leaves it out.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import solver


def warm_kernels(method: str) -> dict[str, Any]:
    """Compile (or load from numba's cache) the kernels a task will call; what that took
    here: ``seconds``, the specialisations ``compiled`` (none when the cache had them), the
    cache ``directory`` and the ``host``."""
    before = solver.kernel_cache().compiled
    t0 = time.perf_counter()
    solver.simulate_batch({"gap": [0.01]}, T=1e-3, method=method)
    use = solver.kernel_cache()
    return {
        "method": method,
        "seconds": time.perf_counter() - t0,
        "compiled": use.compiled - before,
        "directory": use.directory,
        "host": socket.gethostname(),
    }


# What a process started by ``compile_ahead`` runs: the solver alone (no pipeline imports),
# reporting as ``warm_kernels`` does; it ends itself if its parent goes (its stdin closes).
_AHEAD_CODE = """
import json, os, socket, sys, threading, time
threading.Thread(target=lambda: (sys.stdin.read(), os._exit(3)), daemon=True).start()
sys.path[:] = [p for p in sys.path if p]  # the parent's path alone (PYTHONPATH), not ours
import solver
t0 = time.perf_counter()
solver.simulate_batch({"gap": [0.01]}, T=1e-3, method=sys.argv[1])
use = solver.kernel_cache()
print(json.dumps({"method": sys.argv[1], "seconds": time.perf_counter() - t0,
                  "compiled": use.compiled, "directory": use.directory,
                  "file": solver.__file__, "host": socket.gethostname()}), flush=True)
"""


def _ahead_command(method: str) -> list[str]:
    return [sys.executable, "-c", _AHEAD_CODE, method]


class _Ahead:
    """``method``'s kernels compiled into the cache by a process of their own, started now:
    the compile then takes no time from this process's threads (the scheduler of a local
    cluster, the store), and they none from it.  It imports what this process imports
    (its ``sys.path``), so it fills the very cache this process then loads from."""

    def __init__(self, method: str) -> None:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        self.proc = subprocess.Popen(
            _ahead_command(method),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=env,
            text=True,
        )

    def result(self) -> dict[str, Any] | None:
        """What it compiled, or None if it failed (this process then compiles, and says
        why if it fails too)."""
        # read its answer with its stdin still open: closed, it would end itself at once
        assert self.proc.stdout is not None and self.proc.stdin is not None
        try:
            out = self.proc.stdout.read()
            self.proc.wait()
        finally:
            if self.proc.poll() is None:  # interrupted while it waited: it goes too
                self.proc.kill()
                self.proc.wait()
            self.proc.stdin.close()
            self.proc.stdout.close()
        if self.proc.returncode != 0:
            return None
        try:
            return json.loads(out.strip().splitlines()[-1])
        except (ValueError, IndexError):
            return None


_AHEAD: dict[str, _Ahead] = {}


_WARMED = "warmed-{method}"  # beside the kernels in their cache, once a driver loaded them


def _stamps() -> str:
    """What numba's cache entries depend on besides the sources' digest (which names the
    directory): each source file's path, mtime and size (a source touched since, even
    unchanged, makes numba compile again), the Python and numba versions, and the CPU the
    code is compiled for.  A marker with other stamps says nothing."""
    import llvmlite.binding as llvm
    import numba

    root = Path(solver.__file__).parent
    files = {str(p): [p.stat().st_mtime, p.stat().st_size] for p in sorted(root.glob("*.py"))}
    cpu = [llvm.get_host_cpu_name(), llvm.get_host_cpu_features().flatten()]
    return json.dumps(
        {"files": files, "python": sys.version, "numba": numba.__version__, "cpu": cpu}
    )


def _marked(where: str | None, method: str) -> bool:
    """Whether a driver loaded ``method``'s kernels from the cache at ``where`` with the
    sources as they are now."""
    if where is None:
        return False
    try:
        return (Path(where) / _WARMED.format(method=method)).read_text() == _stamps()
    except OSError:
        return False


def _mark(where: str | None, method: str) -> None:
    if where is not None:
        with contextlib.suppress(OSError):
            (Path(where) / _WARMED.format(method=method)).write_text(_stamps())


def compile_ahead(method: str) -> None:
    """Start compiling ``method``'s kernels now, in a process of its own, so that the
    compile overlaps the cluster's start; ``warm_here`` waits for it.  Not when the cache
    already holds them (a driver loaded them from it before: they load in half a second),
    nor when this process has them, nor without a cache."""
    if method in _AHEAD or method in _LOADED:
        return
    where = solver.kernel_cache().directory
    if where is None or _marked(where, method):  # no cache: a compile there would be lost
        return
    _AHEAD[method] = _Ahead(method)


_LOADED: set[str] = set()  # the methods whose kernels this process has


def warm_here(method: str, say: Callable[[str], None] = print, load: bool = True) -> dict[str, Any]:
    """The kernels of ``method`` in the cache and, with ``load``, in this process (loaded
    from the cache that the process started by ``compile_ahead`` filled, or compiled now);
    a compile that took a while is said, once.  Without ``load`` (a driver whose workers
    do the runs), a cache that holds them is left to the workers to load."""
    ahead = _AHEAD.pop(method, None)
    done = ahead.result() if ahead is not None else None
    use = solver.kernel_cache()
    here = use.directory
    cached = (
        done is not None
        and here is not None
        and done.get("directory") == here
        and done.get("file") == solver.__file__  # the same sources, where numba files them
    )
    if not load and method not in _LOADED and (cached or (done is None and _marked(here, method))):
        got = {"method": method, "seconds": 0.0, "compiled": 0, "directory": here}
    else:
        got = warm_kernels(method)
        _LOADED.add(method)
    if done is not None and done.get("compiled"):
        got = {**got, "seconds": done["seconds"] + got["seconds"], "compiled": done["compiled"]}
    where = got["directory"]
    _mark(where, method)
    if got["compiled"] and got["seconds"] >= 1.0:
        after = (
            f"once: later runs load them from {where}"
            if where
            else "and again in every run: no cache location is writable (set NUMBA_CACHE_DIR)"
        )
        say(f"kernels: compiled for this machine in {got['seconds']:.1f} s, {after}")
    return got


def cache_not_shared(driver: dict[str, Any], answers: dict[str, Any]) -> str | None:
    """One line when workers compiled the kernels themselves, after this process had them
    in its cache: their hosts do not see that cache (or none at all)."""
    own = [a for a in answers.values() if isinstance(a, dict) and a.get("compiled")]
    if not own or not driver.get("directory"):  # no cache here: warm_here said so
        return None
    hosts = sorted({str(a.get("host")) for a in own})
    return (
        f"kernels: {len(own)} of {len(answers)} workers (on {', '.join(hosts)}) compiled them "
        f"again, as they do not see the cache at {driver.get('directory')}: set "
        "NUMBA_CACHE_DIR to a directory every node shares (docs/OPERATIONS.md)"
    )
