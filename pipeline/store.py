"""Zarr v3 cubes through xarray: the template, block writes and the completion record.

Order of writes, so that a job stopped anywhere loses nothing and mixes nothing:

1. the template: every coordinate, every variable (filled with its fill value, no chunk
   stored yet), units and long names, the resolved configuration, its hash, versions;
2. per block, its region of every variable (one whole chunk each, by one task);
3. per block, after its data, a flag in ``_progress/done`` (a child group, which
   ``xarray.open_zarr`` does not read).  Chunk presence is never taken to mean "done":
   Zarr skips chunks that hold only the fill value.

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
import subprocess
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import solver

from .config import Config, canonical, code_version, config_hash, differing_keys, result_config
from .plan import Block, Plan

PROGRESS = "_progress"
FORMAT = "vibro-impact-rdo cube v1"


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
    done: np.ndarray  # int8 flag per block of the plan
    origin: str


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
    never leaves the store locked.  Stores at remote URLs are not locked."""
    if "://" in url:
        yield
        return
    import fcntl
    import socket
    import time

    path = Path(url)
    lock_path = path.parent / f".{path.name}.lock"
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a+") as fh:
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
        fh.write(f"pid {os.getpid()} on {socket.gethostname()} since "
                 f"{time.strftime('%Y-%m-%d %H:%M:%S')}")  # fmt: skip
        fh.flush()
        yield  # the lock goes with the file's closing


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

    return fsspec.core.url_to_fs(url)


def exists(url: str) -> bool:
    fs, path = _fs(url)
    return fs.exists(path)


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def template(plan: Plan, cfg: Config):
    """The empty cube as a lazy xarray Dataset (dask arrays of fill values)."""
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
        arr = da.full(plan.shape, v.fill, dtype=v.dtype, chunks=plan.chunks)
        data_vars[v.name] = xr.Variable(plan.dims, arr, variable_attrs(v))
    attrs = {"title": f"vibro-impact {plan.kind} cube", **provenance(cfg),
             "n_blocks": len(plan.blocks)}  # fmt: skip
    return xr.Dataset(data_vars, coords, attrs)


def variable_attrs(v: Variable) -> dict[str, Any]:
    """A result variable's attributes: units, long name, and the status's flags."""
    attrs: dict[str, Any] = {"units": v.units, "long_name": v.long_name}
    if v.name == "status":
        attrs["flag_values"] = [-1] + [int(s) for s in solver.Status]
        attrs["flag_meanings"] = "not_run " + " ".join(s.name.lower() for s in solver.Status)
    return attrs


def provenance(cfg: Config) -> dict[str, Any]:
    """The root attributes every cube of this pipeline has: what it is, the configuration
    (given and resolved) with its hash, the code that computes it, and a fresh store id."""
    return {
        "format": FORMAT,
        "config": canonical(cfg.as_dict()),
        "result_config": canonical(result_config(cfg)),
        "config_hash": config_hash(cfg),
        "code_version": code_version(),
        "package_version": solver.__version__,
        "git_commit": git_commit() or "unknown",
        "impact_power": cfg.spec.impact_power,
        "store_id": uuid.uuid4().hex,  # tasks check it: a replaced store is never written
    }


def create(url: str, plan: Plan, cfg: Config) -> Target:
    """Write the template and an all-zero completion record; return the new store."""
    import zarr

    _arrays.cache_clear()
    ds = template(plan, cfg)
    encoding = {v.name: {"chunks": plan.chunks, "fill_value": v.fill} for v in variables(plan)}
    ds.to_zarr(url, mode="w", compute=False, consolidated=False, zarr_format=3, encoding=encoding)
    root = zarr.open_group(url, mode="r+")
    prog = root.create_group(PROGRESS)
    done = prog.create_array(
        "done", shape=(len(plan.blocks),), chunks=(1,), dtype="int8", fill_value=0
    )
    done.attrs["long_name"] = "1 once block i's data is written (written after the data)"
    return Target(url, str(ds.attrs["store_id"]))


def is_cube(url: str) -> bool:
    """True if ``url`` holds a store this pipeline made (its root says so)."""
    import zarr

    try:
        return zarr.open_group(url, mode="r").attrs.get("format") == FORMAT
    except Exception:  # noqa: BLE001 - unreadable: not ours
        return False


def check_same(url: str, cfg: Config) -> dict[str, Any]:
    """Check that the store at ``url`` is a cube this pipeline made from this configuration
    with this code; return its root attributes.  Raise ``StoreError`` naming the keys that
    differ, or both code versions, otherwise."""
    import zarr

    if not is_cube(url):
        raise StoreError(
            f"`store` {url!r} exists but is not a cube made by this pipeline; choose "
            "another store (overwrite=true replaces only this pipeline's cubes)"
        )
    root = zarr.open_group(url, mode="r", use_consolidated=False)
    attrs = dict(root.attrs)
    if attrs.get("config_hash") != config_hash(cfg):
        stored = json.loads(attrs["result_config"])
        now = json.loads(canonical(result_config(cfg)))
        stored_code, now_code = stored.pop("code", None), now.pop("code", None)
        keys = differing_keys(stored, now)
        code = ""
        if stored_code != now_code:
            code = (f"computed by code version {stored_code}; this is code version {now_code}, "
                    "whose results may differ")  # fmt: skip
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


def open_existing(url: str, cfg: Config) -> tuple[np.ndarray, Target] | None:
    """Check that the store at ``url`` was made from this configuration by this code;
    return its completion flags and target, or None if its template was never finished (a
    job stopped while creating it: nothing was computed, it can be made anew).  Raise
    ``StoreError`` for anything else."""
    import zarr

    attrs = check_same(url, cfg)
    root = zarr.open_group(url, mode="r", use_consolidated=False)
    try:
        done = np.asarray(root[PROGRESS]["done"][:])
    except Exception:  # noqa: BLE001 - no record: the template was never finished
        return None
    return done, Target(url, str(attrs["store_id"]))


def open_for_run(url: str, plan: Plan, cfg: Config, *, overwrite: bool = False) -> Opened:
    """The store at ``url`` ready for ``plan``: created if absent; replaced if ``overwrite``
    (only a cube this pipeline made); remade if it was left before its completion record;
    otherwise resumed if it was made from the same configuration by the same code.  Raises
    ``StoreError`` (nothing touched) when it cannot be used."""
    origin = "new"
    if exists(url):
        if overwrite:
            remove_cube(url)
        else:
            existing = open_existing(url, cfg)
            if existing is not None:
                done, target = existing
                return Opened(target, done, "resumed")
            remove(url)
            origin = "remade"
    return Opened(create(url, plan, cfg), np.zeros(len(plan.blocks), dtype=np.int8), origin)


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
    template, and opening them costs more than writing a chunk."""
    import zarr

    _check_id(url, store_id)
    root = zarr.open_group(url, mode="r+")
    return {n: root[n] for n in names}


def _check_id(url: str, store_id: str) -> None:
    """Refuse to write into a store that is no longer the one the task was planned for (a
    store replaced at the same URL while a long-lived worker held handles to the old one).
    One small metadata read per block."""
    import zarr

    if zarr.open_group(url, mode="r", use_consolidated=False).attrs.get("store_id") != store_id:
        raise StoreReplaced(f"the store at {url!r} was replaced; this task belongs to the old one")


def write_block(target: Target, plan: Plan, block: Block, arrays: dict[str, np.ndarray]) -> None:
    """Write one block's region of every variable (one whole chunk each)."""
    opened = _arrays(target.url, target.store_id, tuple(v.name for v in variables(plan)))
    _check_id(target.url, target.store_id)
    for name, arr in opened.items():
        arr[block.region] = arrays[name]


def mark_done(target: Target, indices: list[int]) -> None:
    """Set the completion flags of blocks whose data is written (checking, as the block
    writes do, that the store is still the one they were written into)."""
    key = f"{PROGRESS}/done"
    done = _arrays(target.url, target.store_id, (key,))[key]
    _check_id(target.url, target.store_id)
    for i in indices:
        done[i] = 1


def add_run_time(url: str, compute_seconds: float, wall_seconds: float) -> None:
    """Accumulate the workers' compute time over runs and keep the last run's wall time."""
    import zarr

    root = zarr.open_group(url, mode="r+")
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
    import zarr

    return np.asarray(zarr.open_group(url, mode="r")[PROGRESS]["done"][:])
