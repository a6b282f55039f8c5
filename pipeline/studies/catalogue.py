"""Which cube is which (``python -m pipeline action=list``): each cube in a directory with
its kind, its cases, its bound on the electric power, its state and when it was last
written, as the cube itself records them (a name says nothing: any name may hold any
study, and a default name holds only a hash)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from .. import store
from ..analysis import Bound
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
    state: str
    written: str
    mtime: float

    def row(self) -> tuple[str, ...]:
        return (self.name, self.kind, self.cases, self.bound, self.state, self.written)


HEADER = ("cube", "kind", "cases", "bound", "state", "last written")


def _written(path: Path) -> float:
    root = path / "zarr.json"  # rewritten by every change of the root attributes
    return (root if root.exists() else path).stat().st_mtime


def entry(path: Path) -> Entry:
    """What the cube at ``path`` records, read without writing (and without reading its
    chunks: ``action=report`` checks those)."""
    mtime = _written(path)
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(mtime))
    url = str(path)
    try:
        with store.exclusive(url, reader=True):
            meta = store.cube_meta(url)
            state = study_of_cube(url).partial(url) or "finished"
            if meta.answers:
                state += f", answers for {len(meta.designs())} of {len(meta.cases)} cases"
            bound = NONE if meta.bound is None else Bound(*meta.bound).text()
            return Entry(
                path.name,
                meta.kind,
                ", ".join(meta.cases) or NONE,
                bound,
                state,
                when,
                mtime,
            )
    except store.StoreError as exc:
        text = str(exc)
        state = (
            "being written by a study now"
            if "being written" in text or "in use by" in text
            else "not a cube of this pipeline"
        )
    except Exception as exc:  # noqa: BLE001 - whatever it is, it is not a cube we can read
        state = f"unreadable ({type(exc).__name__})"
    return Entry(path.name, NONE, NONE, NONE, state, when, mtime)


def listing(directory: Path) -> list[Entry]:
    """Every ``*.zarr`` directory in ``directory``, newest first."""
    found = [entry(p) for p in directory.glob("*.zarr") if p.is_dir()]
    return sorted(found, key=lambda e: e.mtime, reverse=True)


def print_listing(where: str | None) -> int:
    """``action=list``: the table of the cubes in ``where`` (by default results/)."""
    from ..config import ConfigError

    directory = where or "results"
    if not is_local(directory):
        raise ConfigError(
            f"`store` for action=list must be a local directory (the one to list); got "
            f"{directory!r}"
        )
    path = Path(store.normalize(directory))
    if where is None and not path.exists():
        print(f"no cube in {directory}/ (run a study first: python -m pipeline)")
        return 0
    if not path.is_dir():
        raise ConfigError(
            f"`store` for action=list must be a directory of cubes; {str(path)!r} is not one "
            "(run a study first: python -m pipeline)"
        )
    entries = listing(path)
    if not entries:
        print(f"no cube in {directory}/ (run a study first: python -m pipeline)")
        return 0
    rows = [HEADER, *(e.row() for e in entries)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(HEADER))]
    print(f"cubes in {directory}/, newest first ({len(entries)}):")
    for r in rows:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    return 0
