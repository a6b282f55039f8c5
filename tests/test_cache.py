"""numba's cache never serves a stale kernel: each setup in fresh processes, each with its
own copy of the solver package, edited between runs in ``_model.py`` only, which a kernel
of another file calls and which numba alone would not notice.  That kernel is a small one
of the copy's own (``_probe.probe``, which calls ``_model.derive``, the function the
event kernels call first), made by the same ``_cache.kernel`` and cached by the same
``_cache.enable`` as every kernel of the solver, so that each setup compiles in a second
rather than the event kernels' minute; ``test_the_kernels_cache_in_the_keyed_directory_only``
checks that the solver's own kernels are cached there too."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import solver
from solver import _cache

SOLVER_DIR = Path(solver.__file__).resolve().parent

# A kernel of the copy's own, in a file of its own: it calls _model.derive, so numba caches
# derive's code inside it, keyed on _probe.py's stamp alone.
PROBE = """
import numpy as np

from ._cache import kernel
from ._model import N_DERIVED, Q_CINT, derive


@kernel()
def probe(row):
    q = np.empty(N_DERIVED)
    derive(row, q)
    return q[Q_CINT]
"""

RUN = r"""
import json, os, numba
before = numba.config.CACHE_DIR
import solver
from solver import _cache
from solver._probe import probe
root = _cache.enable()
row = solver.Parameters.from_ratios(stiffness_ratio=1580.0, gap=0.011).as_row()
print(json.dumps({
    "solver": solver.__file__,
    "result": [float(probe(row))],
    "dir": str(root),
    "cache_path": probe.stats.cache_path,
    "hits": sum(probe.stats.cache_hits.values()),
    "config_restored": numba.config.CACHE_DIR == before,
    "in_tree_writable": os.access(os.path.dirname(solver.__file__), os.W_OK),
}))
"""

# c_int = 2 zeta_int sqrt(m_h k_h1): a changed factor changes every impacting run.
EDIT = ("q[Q_CINT] = 2.0 * p[_I_ZETA]", "q[Q_CINT] = 2.5 * p[_I_ZETA]")


def _copy_solver(root: Path) -> Path:
    """A copy of the package's sources (no caches) under root; returns its directory."""
    pkg = root / "solver"
    pkg.mkdir(parents=True)
    for f in SOLVER_DIR.glob("*.py"):
        shutil.copy2(f, pkg / f.name)
    (pkg / "_probe.py").write_text(PROBE)
    return pkg


def _env(root: Path, user_cache: Path, numba_cache: Path | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(root), XDG_CACHE_HOME=str(user_cache), HOME=str(user_cache))
    if numba_cache is not None:
        env["NUMBA_CACHE_DIR"] = str(numba_cache)
    return env


def _run(code: str, env: dict[str, str], prefix: list[str] | None = None) -> dict:
    # run in the copy's root: with -c, the working directory comes first on sys.path
    out = subprocess.run(
        [*(prefix or []), sys.executable, "-B", "-c", code],
        env=env,
        cwd=env["PYTHONPATH"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _edit_model(pkg: Path) -> None:
    model = pkg / "_model.py"
    text = model.read_text()
    assert text.count(EDIT[0]) == 1
    mode = model.stat().st_mode
    model.chmod(mode | stat.S_IWUSR)
    model.write_text(text.replace(*EDIT))
    model.chmod(mode)


def _check_never_stale(
    pkg: Path, env: dict[str, str], where: Path, prefix: list[str] | None = None
) -> dict:
    """Run, edit _model.py, run twice more: the edit is seen, and its kernel is cached."""
    first = _run(RUN, env, prefix)
    assert Path(first["solver"]).parent == pkg  # the copy, not the checkout
    assert Path(first["dir"]).parent == where
    assert first["config_restored"]
    _edit_model(pkg)
    edited = _run(RUN, env, prefix)
    assert edited["result"] != first["result"]  # the old kernel was not served
    assert edited["hits"] == 0 and edited["dir"] != first["dir"]
    again = _run(RUN, env, prefix)
    assert again["result"] == edited["result"]
    assert again["hits"] >= 1  # loaded from the cache, not compiled
    assert list(Path(again["cache_path"]).glob("_probe.probe-*.nbi"))
    assert Path(again["cache_path"]).is_relative_to(Path(again["dir"]))
    return first


def test_in_tree_cache_is_keyed_on_the_sources(tmp_path):
    pkg = _copy_solver(tmp_path / "src")
    env = _env(tmp_path / "src", tmp_path / "user-cache")
    _check_never_stale(pkg, env, pkg / "__pycache__")
    assert not (tmp_path / "user-cache").exists()


def test_numba_cache_dir_is_keyed_on_the_sources(tmp_path):
    pkg = _copy_solver(tmp_path / "src")
    numba_cache = tmp_path / "numba-cache"
    env = _env(tmp_path / "src", tmp_path / "user-cache", numba_cache)
    _check_never_stale(pkg, env, numba_cache)
    assert not (pkg / "__pycache__").exists()  # nothing beside the sources
    assert not (tmp_path / "user-cache").exists()


def _read_only(path: Path) -> None:
    for p in [path, *path.rglob("*")]:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _writable(path: Path) -> None:
    for p in [path, *path.rglob("*")]:
        p.chmod(p.stat().st_mode | stat.S_IWUSR)


# Root ignores file modes through CAP_DAC_OVERRIDE; without it (and its two relatives) the
# modes hold for root as for anyone.
DROP_OVERRIDES = ["setpriv", "--bounding-set=-dac_override,-dac_read_search,-fowner", "--"]


def _read_only_prefix() -> list[str]:
    """What makes a read-only tree really read-only for the runs: nothing for a user; for
    root, dropping the capabilities that override file modes."""
    if os.geteuid() != 0:
        return []
    try:
        subprocess.run([*DROP_OVERRIDES, "true"], check=True, capture_output=True)
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(
            f"root, and cannot drop CAP_DAC_OVERRIDE ({exc}): the package cannot be "
            "made read-only; the unit tests below cover the fallback"
        )
    return DROP_OVERRIDES


def _set_writable(path: Path, writable: bool) -> None:
    w = stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH
    for p in [path, *path.rglob("*")]:
        mode = p.stat().st_mode
        p.chmod(mode | stat.S_IWUSR if writable else mode & ~w)


def test_read_only_install_falls_back_to_a_keyed_per_user_cache(tmp_path):
    prefix = _read_only_prefix()
    pkg = _copy_solver(tmp_path / "src")
    user_cache = tmp_path / "user-cache"
    _set_writable(tmp_path / "src", False)
    try:
        first = _check_never_stale(
            pkg, _env(tmp_path / "src", user_cache), user_cache / "numba", prefix
        )
        assert not first["in_tree_writable"]  # the runs really could not write in-tree
        assert not (pkg / "__pycache__").exists()
    finally:
        _set_writable(tmp_path / "src", True)


EDITED_AFTER_IMPORT = r"""
import json, pathlib, solver
from solver import _cache
from solver._probe import probe
model = pathlib.Path(solver.__file__).parent / "_model.py"
model.write_text(model.read_text().replace(*EDIT))  # edited while this process runs
row = solver.Parameters.from_ratios(stiffness_ratio=1580.0, gap=0.011).as_row()
print(json.dumps({"result": [float(probe(row))], "dir": str(_cache.enable()),
                  "version": solver.code_version()}))
""".replace("*EDIT", repr(EDIT).join(["*", ""]))


def test_a_source_edited_after_import_never_names_the_cache(tmp_path):
    """The code in memory is what is compiled: it must be cached under the digest of the
    sources it was imported from, never under the edited ones' (else every later process
    with the edited sources would load the old kernel)."""
    _copy_solver(tmp_path / "src")
    env = _env(tmp_path / "src", tmp_path / "user-cache")
    before = _run(RUN, env)
    during = _run(EDITED_AFTER_IMPORT, env)
    assert during["result"] == before["result"]  # the old code ran, as imported
    assert during["dir"] == before["dir"]  # and was cached as the old code
    after = _run(RUN, env)  # a fresh process with the edited sources
    assert after["result"] != before["result"] and after["dir"] != before["dir"]
    assert after["hits"] == 0


@pytest.mark.parametrize("numba_cache_dir", [False, True], ids=["in-tree", "NUMBA_CACHE_DIR"])
def test_import_writes_no_file(tmp_path, numba_cache_dir):
    pkg = _copy_solver(tmp_path / "src")
    env = _env(
        tmp_path / "src",
        tmp_path / "user-cache",
        tmp_path / "numba-cache" if numba_cache_dir else None,
    )
    before = sorted(tmp_path.rglob("*"))
    out = _run("import json, solver; print(json.dumps(solver.__file__))", env)
    assert Path(out).parent == pkg
    assert sorted(tmp_path.rglob("*")) == before


def test_the_cache_locations_follow_numbas_order(tmp_path):
    key = "0123456789abcdef"
    digest = key + "0" * 48
    pkg, user = tmp_path / "pkg", tmp_path / "user"
    assert list(_cache.candidates(digest, str(tmp_path / "nc"), pkg, user)) == [
        tmp_path / "nc" / f"solver-{key}",
        pkg / "__pycache__" / f"numba-{key}",
        user / f"solver-{key}",
    ]
    assert list(_cache.candidates(digest, "", pkg, user)) == [
        pkg / "__pycache__" / f"numba-{key}",
        user / f"solver-{key}",
    ]


def test_an_unusable_location_falls_through_and_none_usable_means_uncached(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")  # no directory can be made below a file, not even by root
    good = tmp_path / "ok"
    assert not _cache.usable(blocker / "cache")
    assert _cache.choose([blocker / "cache", good]) == good and _cache.usable(good)
    assert _cache.choose([blocker / "x", blocker / "y"]) is None


def test_the_kernels_cache_in_the_keyed_directory_only():
    root = _cache.enable()  # this session's solver (conftest has run the kernels)
    assert root is not None and root.name.endswith(_cache.digest()[:16])
    from solver._event import integrate, integrate_batch
    from solver._paper import integrate_paper_batch

    for disp in (integrate, integrate_batch, integrate_paper_batch):
        assert Path(disp.stats.cache_path).is_relative_to(root)


def test_a_cache_argument_is_refused():
    with pytest.raises(TypeError, match="do not pass `cache`"):
        _cache.kernel(cache=True)
