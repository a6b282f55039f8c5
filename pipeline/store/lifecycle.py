"""A store's lifecycle for a run: ``open_for_run`` creates the cube, resumes it, remakes
one left before its completion record, or refuses (``StoreError``).  A store made from
another configuration is refused, naming the keys that differ, and one computed by other
code is refused, naming both code versions; nothing is deleted unless ``overwrite`` is
set, and then only a cube this pipeline made.  ``check_usable`` makes the refusals that
need no writing, before any cluster is started."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from ..config import Config
from ..plan import Plan
from ..provenance import canonical, config_hash, differing_keys, result_config
from .base import FAMILY, StoreError, _fs, check_layout, exists, is_cube, root_attrs
from .grid import (
    Opened,
    Target,
    _chunk_sizes,
    _record_damaged,
    coordinate_damage,
    create,
    read_record,
    remove,
    rewrite_coordinates,
    verify,
)
from .schema import RESULTS, format_of


def check_same(url: str, cfg: Config) -> dict[str, Any]:
    """Check that the store at ``url`` is a cube this pipeline made from this configuration
    with this code; return its root attributes.  Raise ``StoreError`` naming the keys that
    differ, or both code versions, otherwise."""
    attrs = root_attrs(url)
    kind = str(attrs.get("format", ""))
    if not kind.startswith(FAMILY):
        raise StoreError(
            f"`store` {url!r} exists but is not a cube made by this pipeline; choose "
            "another store (overwrite=true replaces only this pipeline's cubes)"
        )
    want = format_of(cfg.sweep.kind)
    if kind != want:
        raise StoreError(
            f"`store` {url!r} is a cube of an earlier format or of another kind ({kind!r}; "
            f"this study writes {want!r}), so it is not resumed; set overwrite=true to "
            "compute it anew, or choose another store"
        )
    check_layout(url, attrs)
    if attrs.get("config_hash") != config_hash(cfg):
        stored = json.loads(attrs["result_config"])
        now = json.loads(canonical(result_config(cfg)))
        stored_code, now_code = stored.pop("code", None), now.pop("code", None)
        keys = differing_keys(stored, now)
        code = ""
        if stored_code != now_code:
            code = (
                f"computed by code version {stored_code}; this is code version {now_code}, "
                "whose results may differ"
            )
        if not keys:
            raise StoreError(
                f"`store` {url!r} holds a cube {code or 'of unknown origin'}, so it is not "
                "resumed; set overwrite=true to compute it anew, or choose another store"
            )
        shown = ", ".join(keys[:12]) + (" ..." if len(keys) > 12 else "")
        also = f", and it was {code}" if code else ""
        again = "" if code else "rerun with the same configuration to resume, "
        raise StoreError(
            f"`store` {url!r} holds a cube made from a different configuration "
            f"(differing keys: {shown}){also}; {again}choose another store, or set "
            "overwrite=true to start anew"
        )
    return attrs


def half_made(url: str) -> bool:
    """A cube of ours stopped before its root's attributes were written: the root has no
    format, every result variable's metadata is there, and no chunk of any of them is.
    Nothing was computed in it, so it is remade like any store left before its template
    was complete."""
    if "format" in root_attrs(url):
        return False
    fs, path = _fs(url)
    base = path.rstrip("/")
    try:
        if not all(fs.isfile(f"{base}/{v.name}/zarr.json") for v in RESULTS):
            return False
    except OSError:
        return False
    return not any(_chunk_sizes(url, v.name) for v in RESULTS)


def open_for_run(url: str, plan: Plan, cfg: Config, *, overwrite: bool = False) -> Opened:
    """The store at ``url`` ready for ``plan``: created if absent; replaced if ``overwrite``
    (only a cube this pipeline made); remade if it was left before its template was
    complete; otherwise resumed if it was made from the same configuration by the same
    code, its damaged blocks undone.  Raises ``StoreError`` (nothing touched) when it
    cannot be used."""
    origin = "new"
    if exists(url) and half_made(url):
        remove(url)
        origin = "remade"
    elif exists(url):
        if overwrite:
            remove_cube(url)
        else:
            existing = open_existing(url, plan, cfg)
            if existing is not None:
                return existing
            remove(url)
            origin = "remade"
    try:
        target = create(url, plan, cfg)
    except OSError as exc:  # a full disk, no permission: the half-made store is remade later
        raise StoreError(
            f"`store` {url!r} could not be made ({type(exc).__name__}: {exc}); nothing was "
            "computed: make room (or fix the location) and run the same command again"
        ) from None
    return Opened(target, np.zeros(len(plan.blocks), dtype=np.int8), origin)


def remove_cube(url: str) -> None:
    """Remove the store at ``url`` for ``overwrite=true``: only a cube this pipeline made
    (``StoreError`` otherwise, nothing touched)."""
    if not is_cube(url) and not half_made(url):
        raise StoreError(
            f"`store` {url!r} exists but is not a cube made by this pipeline; "
            "overwrite=true replaces only those: remove it yourself or choose "
            "another store"
        )
    remove(url)


def check_usable(url: str, cfg: Config, *, overwrite: bool = False) -> bool:
    """The refusals of ``open_for_run`` that need no writing, made before a cluster is
    started: a store of another configuration or code, or not a cube, is a ``StoreError``
    while nothing has been made or started.  True if ``open_for_run`` will resume the
    store as it is (it makes nothing), so that what it lacks is known before a cluster."""
    if not exists(url) or half_made(url):
        return False
    if overwrite:
        if not is_cube(url):
            remove_cube(url)  # raises, naming the rule
        return False
    attrs = check_same(url, cfg)
    if attrs.get("complete") and read_record(url) is None:
        raise StoreError(_record_damaged(url, "it is missing"))
    return bool(attrs.get("complete"))


def open_existing(url: str, plan: Plan, cfg: Config) -> Opened | None:
    """Check that the store at ``url`` was made from this configuration by this code and
    verify its done blocks; return it ready to resume (blocks found damaged are undone), or
    None if its template was never finished (a job stopped while creating it: nothing was
    computed, it can be made anew).  Raise ``StoreError`` for anything else."""
    attrs = check_same(url, cfg)
    record = read_record(url, len(plan.blocks))
    if record is None or not attrs.get("complete"):
        if attrs.get("complete"):
            raise StoreError(_record_damaged(url, "it is missing"))
        if record is not None and record.done.any():  # never made that way: not ours to drop
            raise StoreError(
                f"`store` {url!r} is not marked complete, yet records "
                f"{int(record.done.sum())} blocks done; nothing was removed: set "
                "overwrite=true to compute it anew, or choose another store"
            )
        return None
    damage = verify(url, plan, record)  # the metadata first: damaged, it is named
    coordinates = coordinate_damage(url, plan)
    if coordinates:
        rewrite_coordinates(url, plan, coordinates)
    done = record.done.copy()
    for d in damage:
        done[d.block] = 0
    return Opened(
        Target(url, str(attrs["store_id"])), done, "resumed", tuple(damage), tuple(coordinates)
    )
