"""Zarr v3 cubes through xarray: the template, block writes and the completion record.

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

``open_for_run`` is the store's whole lifecycle for a run: it creates the cube, resumes
it, remakes one left before its completion record, or refuses (``StoreError``).  A store
made from another configuration is refused, naming the keys that differ, and one computed
by other code is refused, naming both code versions; nothing is deleted unless
``overwrite`` is set, and then only a cube this pipeline made.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import solver

from . import provenance as prov
from .config import Config
from .plan import Block, Plan
from .provenance import canonical, config_hash, differing_keys, result_config

PROGRESS = "_progress"
FORMAT = "vibro-impact-rdo cube v2"
FAMILY = "vibro-impact-rdo cube"  # earlier formats start so: told apart, never resumed
RECORD_CHUNK = 8192  # blocks per chunk of the completion record


@dataclass(frozen=True)
class Variable:
    name: str
    dtype: str
    fill: Any
    units: str
    long_name: str


RESULTS = (
    Variable("pi_imp", "float64", np.nan, "W", "sum of the impacts' mean powers (pi_imp)"),
    Variable("pi_elec", "float64", np.nan, "W", "mean electric power (pi_elec)"),
    Variable("n_imp", "int32", -1, "1", "number of impacts"),
    Variable("n_slide", "int32", -1, "1", "number of sliding phases"),
    Variable("slide_time", "float64", np.nan, "s", "time spent sliding"),
    Variable("max_penetration", "float64", np.nan, "m", "largest penetration into the barrier"),
    Variable("n_steps", "int32", -1, "1", "integrator steps attempted"),
    Variable("status", "int8", -1, "1", "run status (solver.Status; -1 not run)"),
)
SAMPLED = (
    Variable("k_h1", "float64", np.nan, "N/m", "sampled hammer suspension stiffness K_h1"),
    Variable("k_i", "float64", np.nan, "N/m", "sampled barrier stiffness K_i"),
    Variable("c_i", "float64", np.nan, "N s/m", "sampled barrier damping C_i"),
)


class StoreError(Exception):
    """The store at ``store`` cannot be used for this run; the message says why and what to
    do instead."""


class StoreReplaced(RuntimeError):
    """The store at a URL is no longer the one a task was planned for."""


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


COORD_ATTRS = {
    "case": ("1", "uncertainty case (docs/MODEL.md section 7)"),
    "stiffness_ratio": ("rad^2/s^2", "k_h1 / m_h (design)"),
    "gap": ("m", "barrier gap g (design)"),
    "sample": ("1", "Monte Carlo sample"),
    "mass_ratio": ("1", "m_c / m_h"),
    "eccentricity": ("m", "pin eccentricity Delta"),
}


@contextlib.contextmanager
def exclusive(url: str) -> Iterator[None]:
    """Hold the store for one run: a second run on the same local store is refused with
    ``StoreError`` naming the holder.  The operating system's file lock (flock) on a file
    beside the store is released when its process ends, however it ends, so a killed run
    never leaves the store locked.  A store at a URL (S3) is held by a lease beside it
    (``lease``)."""
    if "://" in url:
        with lease(url):
            yield
        return
    import fcntl

    path = Path(url)
    for above in path.parents:  # the nearest that exists must be a directory
        if above.exists():
            if not above.is_dir():
                raise StoreError(
                    f"`store` {url!r} cannot be made: {str(above)!r} is a file, "
                    "not a directory; choose another store"
                )
            break
    lock_path = path.parent / f".{path.name}.lock"
    try:
        lock_path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(lock_path, "a+")  # noqa: SIM115 - closed by the with below
    except OSError as exc:
        raise StoreError(
            f"`store` {url!r} cannot be used: its lock {str(lock_path)!r} cannot "
            f"be made ({type(exc).__name__}: {exc}); choose a store in a "
            "directory you can write to"
        ) from None
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            raise StoreError(
                f"`store` {url!r} is in use by another run ({holder}); wait for it to "
                "finish, or choose another store"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(_holder())
        fh.flush()
        yield  # the lock goes with the file's closing


def _holder() -> str:
    import socket

    return f"pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}"


# A lease not renewed for LEASE_SECONDS is taken to be a killed run's; it is renewed every
# RENEW_SECONDS.  VIBRO_RDO_LEASE_SECONDS sets another length (the tests shorten it).
LEASE_SECONDS = float(os.environ.get("VIBRO_RDO_LEASE_SECONDS", "60"))
RENEW_SECONDS = min(10.0, LEASE_SECONDS / 6)
_LEASES: dict[str, threading.Event] = {}  # url -> set once this process's lease is lost


class LeaseLost(StoreError):
    """This run's lease on its store was taken over or could not be renewed in time."""


@contextlib.contextmanager
def lease(url: str) -> Iterator[None]:
    """Hold a store at a URL by a lease object beside it (``<store>.lock``: the holder and
    a token), renewed every ``RENEW_SECONDS`` by a thread.  On S3 every write of it is
    conditional: created only if absent (``If-None-Match``), renewed or taken over only if
    unchanged since it was read (``If-Match`` on its ETag), so of two runs at once exactly
    one holds it.  A lease not renewed for ``LEASE_SECONDS`` (by the object store's own
    time stamp) is a killed run's and is taken over.  A run whose renewal finds another
    holder, or that could not renew for ``LEASE_SECONDS - RENEW_SECONDS``, has lost it:
    its next record of finished blocks raises ``LeaseLost`` and the run stops."""
    fs, path = _fs(url)
    file = f"{path.rstrip('/')}.lock"
    token = uuid.uuid4().hex
    body = json.dumps({"holder": _holder(), "token": token}).encode()
    conditional = "s3" in (fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,))

    def read() -> tuple[dict[str, Any], dict[str, Any]] | None:
        fs.invalidate_cache()
        try:
            info = fs.info(file)
            held = json.loads(fs.cat_file(file))
        except FileNotFoundError:
            return None
        except ValueError:  # torn or foreign: a lease of unknown holder
            held = {}
        return held, info

    def put(**match: Any) -> str | None:
        fs.pipe_file(file, body, **match)
        fs.invalidate_cache()
        return fs.info(file).get("ETag") if conditional else None

    def refuse(held: dict[str, Any], age: float) -> None:
        raise StoreError(
            f"`store` {url!r} is in use by another run ({held.get('holder', 'unknown')}; "
            f"its lease {file} was renewed {age:.0f} s ago); wait for it to finish, or "
            f"choose another store (a lease not renewed for {LEASE_SECONDS:.0f} s is free)"
        )

    try:
        etag = _acquire(fs, file, read, put, refuse, conditional)
    except OSError as exc:  # no such bucket, no permission, no endpoint
        raise StoreError(
            f"`store` {url!r} cannot be used: its lease {file} cannot be "
            f"written ({type(exc).__name__}: {exc}); check the bucket and the "
            "AWS_* environment variables"
        ) from None
    lost = _LEASES[url] = threading.Event()
    stop = threading.Event()

    def renew() -> None:
        nonlocal etag
        last = time.monotonic()
        while not stop.wait(RENEW_SECONDS):
            try:
                etag = put(IfMatch=etag) if conditional else put()
                last = time.monotonic()
            except FileExistsError:
                lost.set()  # another run holds it now
                return
            except Exception:  # noqa: BLE001 - a missed renewal is retried, within limits
                if conditional and _precondition_failed(sys.exc_info()[1]):
                    lost.set()
                    return
                if time.monotonic() - last > LEASE_SECONDS - RENEW_SECONDS:
                    lost.set()
                    return

    thread = threading.Thread(target=renew, name="store-lease", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=30)
        _LEASES.pop(url, None)
        with contextlib.suppress(Exception):
            if not lost.is_set() and ((read() or ({}, {}))[0]).get("token") == token:
                fs.rm_file(file)


def _precondition_failed(exc: BaseException | None) -> bool:
    return exc is not None and "pre-condition" in str(exc).lower()


def _acquire(fs, file: str, read, put, refuse, conditional: bool) -> str | None:
    """Take the lease: create it if absent, take it over if stale; return its ETag."""
    import datetime

    if conditional:
        try:
            return put(mode="create")
        except FileExistsError:
            pass
    found = read()
    if found is None:
        if conditional:  # deleted between the two: try once more
            try:
                return put(mode="create")
            except FileExistsError:
                found = read() or ({}, {})
        else:
            return put()
    held, info = found
    stamp = info.get("LastModified") or info.get("mtime") or info.get("created")
    if isinstance(stamp, datetime.datetime):
        stamp = stamp.timestamp()
    age = time.time() - float(stamp) if stamp is not None else float("inf")
    if age < LEASE_SECONDS:
        refuse(held, age)
    if not conditional:
        return put()
    try:
        return put(IfMatch=info.get("ETag"))  # exactly one of several takers wins
    except Exception as exc:  # noqa: BLE001 - another taker was first
        if _precondition_failed(exc) or isinstance(exc, FileExistsError):
            again = read() or ({}, {})
            refuse(again[0], 0.0)
        raise


def check_lease(url: str) -> None:
    """Raise ``LeaseLost`` if this process held a lease on ``url`` and has lost it."""
    lost = _LEASES.get(url)
    if lost is not None and lost.is_set():
        raise LeaseLost(
            f"`store` {url!r}: this run lost its lease on the store (another run took it "
            "over, or it could not be renewed); it stopped, keeping what it recorded: run "
            "the same command again when the other has finished"
        )


def normalize(url: str) -> str:
    """A local path or ``file://`` URL becomes an absolute plain path (Zarr's local store
    creates its directories, fsspec's local filesystem would not; and workers elsewhere
    must not resolve it against their own working directory).  Other URLs pass."""
    if url.startswith("file://"):
        url = url[len("file://") :]
    if "://" in url:
        return url
    return os.path.abspath(url)


def variables(plan: Plan) -> tuple[Variable, ...]:
    return RESULTS + (SAMPLED if plan.kind == "robust" else ())


def _fs(url: str):
    import fsspec

    try:
        return fsspec.core.url_to_fs(url)
    except (ImportError, ValueError) as exc:  # no filesystem for the scheme
        raise StoreError(
            f"`store` {url!r} cannot be opened ({exc}); for S3 install the s3 "
            "extra (pip install -e '.[s3]')"
        ) from None


def exists(url: str) -> bool:
    fs, path = _fs(url)
    fs.invalidate_cache()  # an object store's listing cache may predate another process
    try:
        return fs.exists(path)
    except OSError as exc:  # no endpoint, no permission
        raise StoreError(
            f"`store` {url!r} cannot be reached ({type(exc).__name__}: {exc}); "
            "check the location and, for S3, the AWS_* environment "
            "variables"
        ) from None


class StoreWriteError(Exception):
    """A block's chunks could not be written into the store (a full disk, no permission,
    the object store refusing): raised by ``write_block`` only, so that it is told apart
    from other failures of a task."""


def template(plan: Plan, cfg: Config):
    """The empty cube as a lazy xarray Dataset.  Each variable is one dask chunk of fill
    values that is never computed (the template is written with ``compute=False``), so its
    cost does not grow with the number of blocks."""
    import dask.array as da
    import xarray as xr

    coords: dict[str, Any] = {}
    for d in plan.dims:
        units, long_name = COORD_ATTRS[d]
        coords[d] = xr.Variable(d, plan.coords[d], {"units": units, "long_name": long_name})
    if plan.kind == "robust":
        for key in ("delta_ki", "delta_ci", "delta_kh1"):
            coords[key] = xr.Variable(
                "case",
                [getattr(case, key) for _, case in plan.cases],
                {"units": "1", "long_name": f"coefficient of variation {key[6:]}"},
            )
        coords["n_computed"] = xr.Variable(
            "case",
            [plan.computed_samples(c) for c in plan.coords["case"]],
            {"units": "1", "long_name": "samples computed per design"},
        )
    data_vars = {}
    for v in variables(plan):
        arr = da.full(plan.shape, v.fill, dtype=v.dtype, chunks=plan.shape)
        data_vars[v.name] = xr.Variable(plan.dims, arr, variable_attrs(v))
    attrs = {
        "title": f"vibro-impact {plan.kind} cube",
        **provenance(cfg),
        "n_blocks": len(plan.blocks),
    }
    return xr.Dataset(data_vars, coords, attrs)


def variable_attrs(v: Variable) -> dict[str, Any]:
    """A result variable's attributes: units, long name, and the status's flags."""
    attrs: dict[str, Any] = {"units": v.units, "long_name": v.long_name}
    if v.name == "status":
        attrs["flag_values"] = [-1] + [int(s) for s in solver.Status]
        attrs["flag_meanings"] = "not_run " + " ".join(s.name.lower() for s in solver.Status)
    return attrs


def provenance(cfg: Config) -> dict[str, Any]:
    """The root attributes of a grid cube (``provenance.attributes``)."""
    return prov.attributes(cfg, FORMAT)


def _codecs() -> list[Any]:
    """Each chunk compressed, then checksummed: a chunk damaged in place fails when read."""
    from zarr.codecs import Crc32cCodec, ZstdCodec

    return [ZstdCodec(), Crc32cCodec()]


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
    ds.to_zarr(url, mode="w", compute=False, consolidated=False, zarr_format=3, encoding=encoding)
    root = zarr.open_group(url, mode="r+", use_consolidated=False)
    prog = root.create_group(PROGRESS)
    n = len(plan.blocks)
    rows = min(n, RECORD_CHUNK)
    done = prog.create_array("done", shape=(n,), chunks=(rows,), dtype="int8", fill_value=0)
    done.attrs["long_name"] = "1 once block i's data is written (written after the data)"
    names = [v.name for v in variables(plan)]
    sizes = prog.create_array(
        "nbytes", shape=(n, len(names)), chunks=(rows, len(names)), dtype="int64", fill_value=0
    )
    sizes.attrs.update(
        {"long_name": "stored bytes of block i's chunk of each variable", "variables": names}
    )
    root.attrs["complete"] = True  # last: the template and its record are whole
    return Target(url, str(ds.attrs["store_id"]))


def root_attrs(url: str) -> dict[str, Any]:
    """The root attributes, read from the store itself; empty where there is no Zarr root
    (a plain directory, a file).  A root that is there but cannot be read is a
    ``StoreError`` naming its file."""
    import zarr

    fs, path = _fs(url)
    file = f"{path.rstrip('/')}/zarr.json"
    if not fs.isfile(file):
        return {}
    try:
        return dict(zarr.open_group(url, mode="r", use_consolidated=False).attrs)
    except Exception as exc:  # noqa: BLE001 - unreadable root: say which file
        raise StoreError(
            f"`store` {url!r} cannot be read: its root metadata {file} is damaged "
            f"({type(exc).__name__}: {exc}); restore it, or remove the store yourself "
            "(overwrite=true replaces only what it can tell is a cube)"
        ) from None


def is_cube(url: str) -> bool:
    """True if ``url`` holds a store this pipeline made, of any format (its root says so)."""
    try:
        return str(root_attrs(url).get("format", "")).startswith(FAMILY)
    except StoreError:
        return False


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
    if kind != FORMAT:
        raise StoreError(
            f"`store` {url!r} is a cube of an earlier format ({kind!r}; this pipeline writes "
            f"{FORMAT!r}), so it is not resumed; set overwrite=true to compute it anew, or "
            "choose another store"
        )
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
        record = Record(np.asarray(done[:]), np.asarray(sizes[:]), tuple(sizes.attrs["variables"]))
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
    if "://" not in url:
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


def verify(url: str, plan: Plan, record: Record) -> list[Damage]:
    """The done blocks whose chunks are missing or not at their recorded size (one listing
    per variable).  A variable whose metadata is damaged is a ``StoreError`` naming its
    file."""
    for name in COORDS_OF[plan.kind]:
        _check_metadata(url, plan, name, coordinate=True)
    for name in record.names:
        _check_metadata(url, plan, name)
    done = np.flatnonzero(record.done)
    damage: list[Damage] = []
    if len(done) == 0:
        return damage
    keys = [chunk_key(plan, plan.blocks[i]) for i in done]
    for j, name in enumerate(record.names):
        stored = _chunk_sizes(url, name)
        for i, key in zip(done, keys, strict=True):
            want = int(record.nbytes[i, j])
            have = stored.get(key)
            if have is None:
                damage.append(Damage(int(i), f"{name}/{key}", "missing"))
            elif have != want:
                damage.append(Damage(int(i), f"{name}/{key}", f"{have} bytes, written as {want}"))
    return damage


# The coordinate arrays of each kind of grid cube (their metadata is checked too).
COORDS_OF = {
    "robust": (
        "case",
        "stiffness_ratio",
        "gap",
        "sample",
        "delta_ki",
        "delta_ci",
        "delta_kh1",
        "n_computed",
    ),
    "sensitivity": ("mass_ratio", "stiffness_ratio", "gap", "eccentricity"),
}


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


def describe(damage: list[Damage], most: int = 4) -> str:
    """The damaged chunks in a few words: the first few files, and how many blocks."""
    blocks = sorted({d.block for d in damage})
    files = ", ".join(f"{d.file} ({d.why})" for d in damage[:most])
    more = f" and {len(damage) - most} more" if len(damage) > most else ""
    n = len(blocks)
    some = f"{n} blocks marked done have" if n != 1 else f"block {blocks[0]}, marked done, has"
    return f"{some} chunks not as written: {files}{more}"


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
    damage = verify(url, plan, record)
    done = record.done.copy()
    for d in damage:
        done[d.block] = 0
    return Opened(Target(url, str(attrs["store_id"])), done, "resumed", tuple(damage))


def open_for_run(url: str, plan: Plan, cfg: Config, *, overwrite: bool = False) -> Opened:
    """The store at ``url`` ready for ``plan``: created if absent; replaced if ``overwrite``
    (only a cube this pipeline made); remade if it was left before its template was
    complete; otherwise resumed if it was made from the same configuration by the same
    code, its damaged blocks undone.  Raises ``StoreError`` (nothing touched) when it
    cannot be used."""
    origin = "new"
    if exists(url):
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
    if not is_cube(url):
        raise StoreError(
            f"`store` {url!r} exists but is not a cube made by this pipeline; "
            "overwrite=true replaces only those: remove it yourself or choose "
            "another store"
        )
    remove(url)


def remove(url: str) -> None:
    _arrays.cache_clear()  # the arrays of a replaced store are gone
    fs, path = _fs(url)
    if fs.exists(path):
        fs.rm(path, recursive=True)


@functools.lru_cache(maxsize=8)
def _arrays(url: str, store_id: str, names: tuple[str, ...]) -> dict[str, Any]:
    """The store's arrays, opened once per process: their metadata never changes after the
    template, and opening them costs more than writing a chunk.  Every chunk is stored,
    even one of fill values only, so that a done block has all its chunks."""
    import zarr

    _check_id(url, store_id)
    root = zarr.open_group(url, mode="r+", use_consolidated=False)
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
        if "://" not in target.url:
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

    root = zarr.open_group(url, mode="r+", use_consolidated=False)
    before = float(root.attrs.get("compute_seconds", 0.0))
    root.attrs.update({"compute_seconds": before + compute_seconds, "wall_seconds": wall_seconds})


def finalize(url: str) -> None:
    """Consolidate the metadata of a finished cube, so that a plain ``xarray.open_zarr``
    opens it in one read and without a warning.  Zarr 3 warns that consolidated metadata
    is an extension of its v3 format: that is the deliberate choice here, taken once per
    finished store (the arrays are readable without it)."""
    import warnings

    import zarr

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Consolidated metadata is currently not")
        zarr.consolidate_metadata(url)


def done_flags(url: str) -> np.ndarray:
    """The blocks' flags, read from the store itself (never its consolidated metadata)."""
    record = read_record(url)
    if record is None:
        raise StoreError(_record_damaged(url, "it is missing"))
    return record.done


def check_whole(url: str) -> None:
    """Raise ``StoreError``, naming the files, if a block the grid cube at ``url`` records
    as done is not in the store as it was written (one listing per variable).  An adaptive
    cube keeps no such record, and passes."""
    attrs = root_attrs(url)
    if "cube" in attrs or "config" not in attrs:
        return
    if attrs.get("format") != FORMAT:
        raise StoreError(
            f"`store` {url!r} is a cube of an earlier format "
            f"({attrs.get('format')!r}; this pipeline reads {FORMAT!r}); report it "
            "with the version that made it, or compute it anew with "
            "overwrite=true"
        )
    plan = _recorded_plan(attrs)
    record = read_record(url, len(plan.blocks))
    if record is None:
        raise StoreError(_record_damaged(url, "it is missing"))
    damage = verify(url, plan, record)
    if damage:
        raise StoreError(
            f"`store` {url!r}: {describe(damage)}; run the same sweep again "
            "(not action=report) to compute them again"
        )


def _recorded_plan(attrs: dict[str, Any]) -> Plan:
    """The plan of the configuration a grid cube records (its root's ``config``)."""
    from .config import load
    from .plan import make_plan

    return make_plan(load(json.loads(attrs["config"])).sweep)


def consolidated(url: str) -> bool:
    """True if the root holds consolidated metadata (read from the root file itself)."""
    fs, path = _fs(url)
    meta = json.loads(fs.cat_file(f"{path.rstrip('/')}/zarr.json"))
    return meta.get("consolidated_metadata") is not None


def unreadable(url: str) -> list[Damage]:
    """The done blocks' chunks that cannot be read back (a checksum that fails, a chunk
    that does not decode), found by reading each; for naming them after a failed read."""
    import zarr

    attrs = root_attrs(url)
    if "cube" in attrs or "config" not in attrs:
        return []
    plan = _recorded_plan(attrs)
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


def check_usable(url: str, cfg: Config, *, overwrite: bool = False) -> None:
    """The refusals of ``open_for_run`` that need no writing, made before a cluster is
    started: a store of another configuration or code, or not a cube, is a ``StoreError``
    while nothing has been made or started."""
    if not exists(url):
        return
    if overwrite:
        if not is_cube(url):
            remove_cube(url)  # raises, naming the rule
        return
    attrs = check_same(url, cfg)
    if attrs.get("complete") and read_record(url) is None:
        raise StoreError(_record_damaged(url, "it is missing"))


def undo(url: str, blocks: list[int]) -> None:
    """Clear the flags of ``blocks`` (found damaged), so that the next run computes them."""
    import zarr

    if blocks:
        done = zarr.open_group(url, mode="r+", use_consolidated=False)[f"{PROGRESS}/done"]
        index = np.array(sorted(set(blocks)), dtype=np.int64)
        done.set_coordinate_selection(index, np.zeros(len(index), dtype=np.int8))
