"""Which cube is which (``python -m pipeline action=list``): each cube in a directory with
its kind, its cases, its bound on the electric power, its state and when it was last
written, as the cube itself records them (a name says nothing: any name may hold any
study, and a default name holds only a hash)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from dataclasses import dataclass
from pathlib import Path

from .. import store
from ..analysis import Bound
from ..config import ConfigError, ModelConf
from ..location import is_local
from .registry import study_of_cube

NONE = "-"


@dataclass(frozen=True)
class Entry:
    """One cube of a listing, as plain text per column."""

    name: str
    kind: str
    cases: str
    bound: str
    computed: str
    state: str
    written: str
    mtime: float

    def row(self) -> tuple[str, ...]:
        return dataclasses.astuple(self)[:-1]  # every column but the sort key


HEADER = ("cube", "kind", "cases", "bound", "computed with", "state", "last written")
# the model's switches as the corrected model has them: only the others are named
CORRECTED = ModelConf().as_dict()


def _written(path: Path) -> float:
    root = path / "zarr.json"  # rewritten by every change of the root attributes
    return (root if root.exists() else path).stat().st_mtime


def _computed(meta) -> str:
    """What tells two cubes of one kind apart: the solver's method and impact-power form,
    the model's switches that are not the corrected model's, the sampling."""
    s = meta.solver
    model = [f"{k}={v}" for k, v in s.get("model", {}).items() if CORRECTED.get(k) != v]
    parts = [str(s.get("method", "?")), f"impact_power={s.get('impact_power', '?')}", *model]
    if "sampling" in meta.attrs:
        parts.append(str(meta.attrs["sampling"]))
    if "T" in s:
        parts.append(f"T={s['T']:g} s")
    return ", ".join(parts)


def entry(path: Path) -> Entry:
    """What the cube at ``path`` records, read without writing it or reading its chunks
    (``action=report`` checks those).  In a directory this user may write, it holds the
    store as a report does (a lock file beside it), so that a cube being written now is
    said so; in a read-only one it reads without the lock."""
    mtime = _written(path)
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(mtime))
    url = str(path)
    none = (NONE,) * 4
    held = (
        store.exclusive(url, reader=True)
        if os.access(path.parent, os.W_OK)
        else contextlib.nullcontext()
    )
    try:
        with held:
            try:
                meta = store.cube_meta(url)
                kind = meta.kind
                state = study_of_cube(url).partial(url) or "finished"
            except Exception:  # noqa: BLE001 - not a cube this pipeline can read
                return Entry(path.name, *none, "not a cube of this pipeline", when, mtime)
            if meta.answers:
                state += f", answers for {len(meta.designs())} of {len(meta.cases)} cases"
            bound = NONE if meta.bound is None else Bound(*meta.bound).text()
            cases = ", ".join(meta.cases) or NONE
            return Entry(path.name, kind, cases, bound, _computed(meta), state, when, mtime)
    except store.StoreError as exc:  # the lock: a study writes it now, or it cannot be had
        text = str(exc)
        busy = "being written" in text or "in use by" in text
        state = "being written by a study now" if busy else f"cannot be read here ({text})"
        return Entry(path.name, *none, state, when, mtime)


def listing(directory: Path) -> list[Entry]:
    """Every ``*.zarr`` directory in ``directory``, newest first."""
    found = [entry(p) for p in directory.glob("*.zarr") if p.is_dir()]
    return sorted(found, key=lambda e: e.mtime, reverse=True)


def print_listing(where: str | None) -> int:
    """``action=list``: the table of the cubes in ``where`` (by default results/)."""
    directory = where or "results"
    if not is_local(directory):
        raise ConfigError(
            f"`store` for action=list must be a local directory (the one to list); got "
            f"{directory!r}"
        )
    path = Path(store.normalize(directory))
    if (path / "zarr.json").exists():
        raise ConfigError(
            f"`store` for action=list must be a directory of cubes; {str(path)!r} is a cube "
            f"itself (action=report store={directory} reports it)"
        )
    if not path.is_dir() and (where is not None or path.exists()):
        raise ConfigError(
            f"`store` for action=list must be a directory of cubes; {str(path)!r} is not one "
            "(run a study first: python -m pipeline)"
        )
    entries = listing(path) if path.is_dir() else []  # results/ not made yet: no cube
    if not entries:
        print(f"no cube in {directory}/ (run a study first: python -m pipeline)")
        return 0
    rows = [HEADER, *(e.row() for e in entries)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(HEADER))]
    print(f"cubes in {directory}/, newest first ({len(entries)}):")
    for r in rows:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    return 0
