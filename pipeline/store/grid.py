"""The grid cube (robust and sensitivity studies): its template, block writes, the
completion record and the finding of damage.

Order of writes, so that a job stopped anywhere loses nothing and mixes nothing:

1. the template, metadata only (its cost does not grow with the number of blocks): every
   coordinate, every variable (no chunk stored yet), units and long names, the resolved
   configuration, its hash, versions; then the empty completion record, and last the root
   attribute ``complete``, so that a store stopped before it is known to hold nothing;
2. per block, its region of every variable (one whole chunk each, by one task, stored even
   where it holds only fill values), each chunk ending in a CRC-32C checksum;
3. per block, after its data, the stored size of each of its chunks and then its flag, in
   the completion record ``_progress`` (a child group, which ``xarray.open_zarr`` does not
   read; chunked in thousands of blocks, so it is read in a few requests).

A block counts as done only if its flag is set *and* each of its chunks is in the store at
the size recorded for it (``verify``): a chunk deleted or truncated since is found by a
listing of the store, before anything is summarised, and its block is computed again.  A
chunk damaged in place fails its checksum when read.  The record and the flags are always
read from the store itself, never from the consolidated metadata of a finished cube.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import Config
from ..location import is_local
from ..plan import Block, Plan
from . import tags
from .base import (
    LAYOUT,
    StoreError,
    StoreReplaced,
    StoreWriteError,
    _cat,
    _fs,
    layout_of,
    root_attrs,
    write_attrs,
)
from .lock import check_lease
from .schema import (
    COORD_ATTRS,
    RESULTS,
    Variable,
    _codecs,
    case_coords,
    check_format,
    provenance,
    sampled_variables,
    variable_attrs,
)
from .tags import writing

PROGRESS = "_progress"


RECORD_CHUNK = 8192  # blocks per chunk of the completion record


@dataclass(frozen=True)
class Target:
    """The store a run writes into: its URL and the id its template was made with (tasks
    check the id, so a store replaced at the same URL is never written by old tasks)."""

    url: str
    store_id: str


@dataclass(frozen=True)
class Opened:
    """A store ready for a run: where, which blocks are already done, and how it came to be
    (``new``, ``resumed``, or ``remade``: left before its completion record, made anew)."""

    target: Target
    done: np.ndarray  # int8 flag per block of the plan (damaged blocks undone)
    origin: str
    damage: tuple[Damage, ...] = ()  # done blocks found not as written, to compute again
    coordinates: tuple[Damage, ...] = ()  # coordinate chunks found not as written, rewritten


def variables(plan: Plan) -> tuple[Variable, ...]:
    """The cube's variables: the results, and the sampled inputs the plan stores."""
    return RESULTS + sampled_variables(plan.sampled)


def template(plan: Plan, cfg: Config):
    """The empty cube as a lazy xarray Dataset.  Each variable is one dask chunk of fill
    values that is never computed (the template is written with ``compute=False``), so its
    cost does not grow with the number of blocks."""
    import dask.array as da
    import xarray as xr

    data_vars = {}
    for v in variables(plan):
        arr = da.full(plan.shape, v.fill, dtype=v.dtype, chunks=plan.shape)
        data_vars[v.name] = xr.Variable(plan.dims, arr, variable_attrs(v))
    attrs = {
        "title": f"vibro-impact {plan.kind} cube",
        **provenance(cfg),
        "n_blocks": len(plan.blocks),
    }
    return xr.Dataset(data_vars, coordinates(plan), attrs)


def coordinates(plan: Plan) -> dict[str, Any]:
    """The cube's coordinates, as xarray Variables: every one follows from the plan."""
    import xarray as xr

    coords: dict[str, Any] = {}
    for d in plan.dims:
        units, long_name = COORD_ATTRS[d]
        coords[d] = xr.Variable(d, plan.coords[d], {"units": units, "long_name": long_name})
    if plan.cases:
        for key, (values, attrs) in case_coords(plan.cases, plan.sampled).items():
            coords[key] = xr.Variable("case", values, attrs)
        coords["n_computed"] = xr.Variable(
            "case",
            [plan.computed_samples(c) for c in plan.coords["case"]],
            {"units": "1", "long_name": "samples computed per design"},
        )
    for j, name in enumerate(DESIGN_OF_CASE if plan.designs else ()):
        units, long_name = COORD_ATTRS[name]
        coords[name] = xr.Variable(
            "case", [d[j] for d in plan.designs], {"units": units, "long_name": long_name}
        )
    return coords


def create(url: str, plan: Plan, cfg: Config) -> Target:
    """Write the template (metadata only) and an empty completion record, then mark the
    store complete; return the new store."""
    import zarr

    _arrays.cache_clear()
    ds = template(plan, cfg)
    encoding = {
        v.name: {"chunks": plan.chunks, "fill_value": v.fill, "compressors": _codecs()}
        for v in variables(plan)
    }
    encoding.update({name: {"compressors": _codecs()} for name in coordinate_names(plan)})
    ds.to_zarr(
        writing(url), mode="w", compute=False, consolidated=False, zarr_format=3, encoding=encoding
    )
    root = zarr.open_group(writing(url), mode="r+", use_consolidated=False)
    prog = root.create_group(PROGRESS)
    n = len(plan.blocks)
    rows = min(n, RECORD_CHUNK)
    done = prog.create_array(
        "done", shape=(n,), chunks=(rows,), dtype="int8", fill_value=0, compressors=_codecs()
    )
    done.attrs["long_name"] = "1 once block i's data is written (written after the data)"
    names = [v.name for v in variables(plan)]
    sizes = prog.create_array(
        "nbytes",
        shape=(n, len(names)),
        chunks=(rows, len(names)),
        dtype="int64",
        fill_value=0,
        compressors=_codecs(),
    )
    sizes.attrs.update(
        {"long_name": "stored bytes of block i's chunk of each variable", "variables": names}
    )
    # last: the template and its record are whole, and their metadata as made
    write_attrs(root, {LAYOUT: layout_of(url), "complete": True})
    return Target(url, str(ds.attrs["store_id"]))


@dataclass(frozen=True)
class Record:
    """A store's completion record: the flag of each block and the stored size of each of
    its chunks (one column per variable, in ``names`` order)."""

    done: np.ndarray  # int8 (n_blocks,)
    nbytes: np.ndarray  # int64 (n_blocks, n_variables)
    names: tuple[str, ...]


def read_record(url: str, n_blocks: int | None = None) -> Record | None:
    """The completion record, read from the store itself in a few requests; None if the
    store has none.  A record that is there but unreadable, or of the wrong length, is a
    ``StoreError``."""
    import zarr

    fs, path = _fs(url)
    if not fs.exists(f"{path.rstrip('/')}/{PROGRESS}"):
        return None
    try:
        prog = zarr.open_group(url, mode="r", use_consolidated=False, zarr_format=3)[PROGRESS]
        done, sizes = prog["done"], prog["nbytes"]
        flags, nbytes = np.asarray(done[:]), np.asarray(sizes[:])
        # a block's sizes are recorded after its data is written and before its flag: with
        # its sizes there, its flag lost (a chunk of the flags deleted) is set again here,
        # and ``verify`` checks its chunks as any done block's
        if nbytes.ndim == 2 and nbytes.shape[1]:
            flags = np.maximum(flags, (nbytes > 0).all(axis=1).astype(flags.dtype))
        record = Record(flags, nbytes, tuple(sizes.attrs["variables"]))
    except Exception as exc:  # noqa: BLE001 - say which part and what to do
        raise StoreError(_record_damaged(url, f"{type(exc).__name__}: {exc}")) from None
    if n_blocks is not None and len(record.done) != n_blocks:
        raise StoreError(
            _record_damaged(url, f"it has {len(record.done)} blocks, the plan {n_blocks}")
        )
    return record


def _record_damaged(url: str, why: str) -> str:
    return (
        f"`store` {url!r}: its completion record {url.rstrip('/')}/{PROGRESS} is damaged "
        f"({why}); which blocks are whole cannot be told, so nothing was computed or "
        "removed: set overwrite=true to compute the cube anew, or choose another store"
    )


def chunk_key(plan: Plan, block: Block) -> str:
    """The key of the block's chunk within a variable (Zarr v3's default encoding)."""
    return "c/" + "/".join(
        str(s.start // c) for s, c in zip(block.region, plan.chunks, strict=True)
    )


def _chunk_sizes(url: str, name: str) -> dict[str, int]:
    """Every stored chunk of a variable and its size in bytes, by one listing."""
    fs, path = _fs(url)
    base = f"{path.rstrip('/')}/{name}/"
    if is_local(url):
        out: dict[str, int] = {}
        for top, _dirs, files in os.walk(base + "c"):
            rel = top[len(base) :]
            for f in files:
                with contextlib.suppress(OSError):  # gone between the listing and the stat
                    out[f"{rel}/{f}"] = os.stat(os.path.join(top, f)).st_size
        return out
    fs.invalidate_cache()
    try:
        found = fs.find(base + "c", detail=True)
    except FileNotFoundError:
        return {}
    finally:
        fs.invalidate_cache()  # the listing must not answer later questions
    strip = base.split("://", 1)[-1]
    return {k.split("://", 1)[-1][len(strip) :]: int(v["size"]) for k, v in found.items()}


@dataclass(frozen=True)
class Damage:
    """A block marked done whose chunk of a variable is not as it was written."""

    block: int
    file: str  # the chunk's path within the store
    why: str


def verify(url: str, plan: Plan, record: Record, *, read: bool | None = None) -> list[Damage]:
    """The done blocks whose chunks are missing or not at their recorded size (one listing
    per variable), and, where ``read`` (by default for a local store), whose bytes fail
    their checksum or the tag of their place (``tags.damage``; one batch of reads per
    variable: on an object store a request per chunk, so a resume there checks sizes
    only, and the report reads them).  A variable whose metadata is damaged is a
    ``StoreError`` naming its file."""
    if read is None:
        read = is_local(url)
    for name in coordinate_names(plan):
        _check_metadata(url, plan, name, coordinate=True)
    for name in record.names:
        _check_metadata(url, plan, name)
    done = np.flatnonzero(record.done)
    damage: list[Damage] = []
    if len(done) == 0:
        return damage
    keys = [chunk_key(plan, plan.blocks[i]) for i in done]
    fs, path = _fs(url)
    for j, name in enumerate(record.names):
        stored = _chunk_sizes(url, name)
        whole = []  # at their recorded size: their bytes are read and their tags checked
        for i, key in zip(done, keys, strict=True):
            want = int(record.nbytes[i, j])
            have = stored.get(key)
            if have is None:
                damage.append(Damage(int(i), f"{name}/{key}", "missing"))
            elif have != want:
                damage.append(Damage(int(i), f"{name}/{key}", f"{have} bytes, written as {want}"))
            elif read:
                whole.append((int(i), key))
        files = [f"{path.rstrip('/')}/{name}/{key}" for _, key in whole]
        for (i, key), got in zip(whole, _cat(fs, files), strict=True):
            why = "missing" if isinstance(got, BaseException) else tags.damage(f"{name}/{key}", got)
            if why is not None:
                damage.append(Damage(i, f"{name}/{key}", why))
    return damage


def coordinate_names(plan: Plan) -> tuple[str, ...]:
    """The cube's coordinate arrays (their metadata is checked too): the dimensions', and
    along the cases each sampled field's law and the samples computed."""
    if not plan.cases:
        return plan.dims
    designs = DESIGN_OF_CASE if plan.designs else ()
    return plan.dims + tuple(case_coords(plan.cases, plan.sampled)) + ("n_computed", *designs)


# A study at one design per case (Sobol indices) has the design along the case axis.
DESIGN_OF_CASE = ("stiffness_ratio", "gap")


def _check_metadata(url: str, plan: Plan, name: str, coordinate: bool = False) -> None:
    fs, path = _fs(url)
    file = f"{path.rstrip('/')}/{name}/zarr.json"
    try:
        meta = json.loads(fs.cat_file(file))
        ok = coordinate and meta.get("node_type") == "array"
        ok = ok or (
            tuple(meta["shape"]) == plan.shape
            and tuple(meta["chunk_grid"]["configuration"]["chunk_shape"]) == plan.chunks
            and meta["chunk_key_encoding"]
            == {"name": "default", "configuration": {"separator": "/"}}
        )
        why = "its shape, chunks or key encoding are not the plan's"
    except Exception as exc:  # noqa: BLE001 - missing or not JSON: named below
        ok, why = False, f"{type(exc).__name__}: {exc}"
    if not ok:
        raise StoreError(
            f"`store` {url!r}: the metadata {file} of {name!r} is damaged ({why}); "
            "restore it, or set overwrite=true to compute the cube anew"
        )


def files(damage: list[Damage], most: int = 4) -> str:
    """The first few damaged files, each with why, and how many more."""
    named = ", ".join(f"{d.file} ({d.why})" for d in damage[:most])
    return named + (f" and {len(damage) - most} more" if len(damage) > most else "")


def why_unreadable(exc: BaseException) -> str:
    """Why a chunk could not be read back, in a few words."""
    if "checksum" in str(exc).lower():
        return "fails its checksum"
    return f"does not decode: {type(exc).__name__}"


def describe(damage: list[Damage], most: int = 4) -> str:
    """The damaged chunks in a few words: the first few files, and how many blocks."""
    blocks = sorted({d.block for d in damage})
    listed = files(damage, most)
    n = len(blocks)
    some = f"{n} blocks marked done have" if n != 1 else f"block {blocks[0]}, marked done, has"
    return f"{some} chunks not as written: {listed}"


@functools.lru_cache(maxsize=8)
def _arrays(url: str, store_id: str, names: tuple[str, ...]) -> dict[str, Any]:
    """The store's arrays, opened once per process: their metadata never changes after the
    template, and opening them costs more than writing a chunk.  Every chunk is stored,
    even one of fill values only, so that a done block has all its chunks."""
    import zarr

    _check_id(url, store_id)
    root = zarr.open_group(writing(url), mode="r+", use_consolidated=False)
    return {n: root[n].with_config({"write_empty_chunks": True}) for n in names}


def _check_id(url: str, store_id: str) -> None:
    """Refuse to write into a store that is no longer the one the task was planned for (a
    store replaced at the same URL while a long-lived worker held handles to the old one).
    One small metadata read per block."""
    import zarr

    root = zarr.open_group(url, mode="r", use_consolidated=False, zarr_format=3)
    if root.attrs.get("store_id") != store_id:
        raise StoreReplaced(f"the store at {url!r} was replaced; this task belongs to the old one")


def write_block(
    target: Target, plan: Plan, block: Block, arrays: dict[str, np.ndarray]
) -> tuple[int, ...]:
    """Write one block's region of every variable (one whole chunk each); return the
    stored size of each chunk, for the completion record."""
    names = tuple(v.name for v in variables(plan))
    opened = _arrays(target.url, target.store_id, names)
    _check_id(target.url, target.store_id)
    fs, path = _fs(target.url)
    key = chunk_key(plan, block)
    try:
        for name, arr in opened.items():
            arr[block.region] = arrays[name]
        if is_local(target.url):
            return tuple(os.stat(f"{path}/{n}/{key}").st_size for n in names)
        fs.invalidate_cache()  # a listing cached by this process predates these chunks
        return tuple(int(fs.size(f"{path.rstrip('/')}/{n}/{key}")) for n in names)
    except OSError as exc:
        raise StoreWriteError(f"{type(exc).__name__}: {exc}") from exc


def mark_done(target: Target, written: list[tuple[int, tuple[int, ...]]]) -> None:
    """Record blocks whose data is written, given as (block index, chunk sizes): the sizes,
    then the flags.  Checks, as the block writes do, that the store is still the one they
    were written into."""
    check_lease(target.url)
    if not written:
        return
    keys = (f"{PROGRESS}/nbytes", f"{PROGRESS}/done")
    opened = _arrays(target.url, target.store_id, keys)
    _check_id(target.url, target.store_id)
    written = sorted(written)
    index = np.array([i for i, _ in written], dtype=np.int64)
    sizes = np.array([s for _, s in written], dtype=np.int64)
    opened[keys[0]].set_orthogonal_selection((index, slice(None)), sizes)
    opened[keys[1]].set_coordinate_selection(index, np.ones(len(index), dtype=np.int8))


def add_run_time(url: str, compute_seconds: float, wall_seconds: float) -> None:
    """Accumulate the workers' compute time over runs and keep the last run's wall time."""
    import zarr

    root = zarr.open_group(writing(url), mode="r+", use_consolidated=False)
    before = float(root.attrs.get("compute_seconds", 0.0))
    write_attrs(root, {"compute_seconds": before + compute_seconds, "wall_seconds": wall_seconds})


def done_flags(url: str) -> np.ndarray:
    """The blocks' flags, read from the store itself (never its consolidated metadata)."""
    record = read_record(url)
    if record is None:
        raise StoreError(_record_damaged(url, "it is missing"))
    return record.done


def check_whole(url: str, plan: Plan) -> None:
    """Raise ``StoreError``, naming the files, if a block the grid cube at ``url`` (made for
    ``plan``) records as done is not in the store as it was written (one listing per
    variable)."""
    check_format(url, plan.kind)
    record = read_record(url, len(plan.blocks))
    if record is None:
        raise StoreError(_record_damaged(url, "it is missing"))
    damage = verify(url, plan, record, read=True)  # the metadata first: damaged, it is named
    if coords := coordinate_damage(url, plan):
        raise StoreError(
            f"`store` {url!r}: {describe_coordinates(coords)}; run the same sweep again "
            "(not action=report) to write them again"
        )
    if damage:
        raise StoreError(
            f"`store` {url!r}: {describe(damage)}; run the same sweep again "
            "(not action=report) to compute them again"
        )


def unreadable(url: str, plan: Plan) -> list[Damage]:
    """The done blocks' chunks of the grid cube at ``url`` (made for ``plan``) that cannot
    be read back (a checksum that fails, a chunk that does not decode), found by reading
    each; for naming them after a failed read."""
    import zarr

    if "config" not in root_attrs(url):
        return []
    root = zarr.open_group(url, mode="r", use_consolidated=False)
    damage: list[Damage] = []
    for v in variables(plan):
        arr = root[v.name]
        for b in plan.blocks:
            try:
                arr[b.region]
            except Exception as exc:  # noqa: BLE001 - each is named
                why = "fails its checksum" if "checksum" in str(exc) else type(exc).__name__
                damage.append(Damage(b.index, f"{v.name}/{chunk_key(plan, b)}", why))
    return damage


def undo(url: str, blocks: list[int]) -> None:
    """Clear the recorded sizes, then the flags, of ``blocks`` (found damaged), so that the
    next run computes them (a block with its sizes recorded counts as done:
    ``read_record``)."""
    import zarr

    if blocks:
        prog = zarr.open_group(writing(url), mode="r+", use_consolidated=False)[PROGRESS]
        index = np.array(sorted(set(blocks)), dtype=np.int64)
        sizes = prog["nbytes"]
        sizes.set_orthogonal_selection(
            (index, slice(None)), np.zeros((len(index), sizes.shape[1]), dtype=sizes.dtype)
        )
        prog["done"].set_coordinate_selection(index, np.zeros(len(index), dtype=np.int8))


def remove(url: str) -> None:
    """Remove the store at ``url`` (the open handles of this process go with it)."""
    _arrays.cache_clear()  # the arrays of a replaced store are gone
    fs, path = _fs(url)
    if fs.exists(path):
        fs.rm(path, recursive=True)


def coordinate_damage(url: str, plan: Plan) -> list[Damage]:
    """The coordinates' chunks that are not the plan's: missing, failing their checksum or
    not decoding, or holding other values.  Every coordinate follows from the plan, so
    they are checked against it, chunk by chunk."""
    import zarr

    want = coordinates(plan)
    root = zarr.open_group(url, mode="r", use_consolidated=False)
    damage: list[Damage] = []
    for name in coordinate_names(plan):
        expected = np.asarray(want[name].values)
        arr = root[name]
        listed = _chunk_sizes(url, name)
        step = arr.chunks[0]
        for i in range(-(-len(expected) // step)):
            key = f"c/{i}"
            if key not in listed:
                damage.append(Damage(-1, f"{name}/{key}", "missing"))
                continue
            try:
                got = np.asarray(arr.get_block_selection((i,)))
            except Exception as exc:  # noqa: BLE001 - each is named
                why = why_unreadable(exc)
                damage.append(Damage(-1, f"{name}/{key}", why))
                continue
            if not np.array_equal(got, expected[i * step : (i + 1) * step]):
                damage.append(Damage(-1, f"{name}/{key}", "not the plan's values"))
    return damage


def rewrite_coordinates(url: str, plan: Plan, damage: list[Damage]) -> None:
    """Write the damaged coordinates again from the plan (their chunks removed first, so
    that none is read back)."""
    import zarr

    fs, path = _fs(url)
    names = sorted({d.file.split("/", 1)[0] for d in damage})
    for d in damage:
        with contextlib.suppress(FileNotFoundError):
            fs.rm_file(f"{path.rstrip('/')}/{d.file}")
    fs.invalidate_cache()
    want = coordinates(plan)
    root = zarr.open_group(writing(url), mode="r+", use_consolidated=False)
    for name in names:
        root[name].with_config({"write_empty_chunks": True})[:] = np.asarray(want[name].values)


def describe_coordinates(damage: list[Damage], most: int = 4) -> str:
    return f"coordinates not as written: {files(damage, most)}"
