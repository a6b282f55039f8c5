"""Where a store is: its location (local path or fsspec URL), its filesystem, its root
attributes, and the errors every part of the store layer raises."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from ..location import is_local
from ..meta import CubeMeta

FAMILY = "vibro-impact-rdo cube"  # earlier formats start so: told apart, never resumed


class StoreError(Exception):
    """The store at ``store`` cannot be used for this run; the message says why and what to
    do instead."""


def object_store_error(exc: BaseException, url: str) -> StoreError | None:
    """The error of an object store's client (botocore's: an endpoint not reached, no
    credentials, a refused request) as a ``StoreError`` naming the store and what to set;
    None for any other exception.  botocore's errors are not ``OSError``s."""
    kind = type(exc)
    if not any(c.__module__.split(".")[0] in ("botocore", "aiobotocore") for c in kind.__mro__):
        return None
    name = kind.__name__
    if name == "NoCredentialsError" or "Credential" in name:
        return StoreError(
            f"`store` {url!r}: no credentials for the object store ({exc}); set "
            "AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, or AWS_PROFILE"
        )
    if "Endpoint" in name or "Connect" in name or "Timeout" in name:
        return StoreError(
            f"`store` {url!r}: the object store cannot be reached ({exc}); check "
            "AWS_ENDPOINT_URL (or the endpoint in your AWS configuration) and the network; "
            "what is done is kept"
        )
    return StoreError(f"`store` {url!r}: the object store refused a request ({name}: {exc})")


class StoreReplaced(RuntimeError):
    """The store at a URL is no longer the one a task was planned for."""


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


# The root attributes' seal: a digest of each of them, written with them, so that an
# attribute changed afterwards (a flipped bit in a recorded answer or configuration) is
# found before anything is read from it.  A root is sealed once it is marked whole (the
# grid cube's ``complete``, the adaptive cube's ``template``), and every later write of its
# attributes goes through ``write_attrs``.
SEAL = "seal"
WHOLE = ("complete", "template")  # the attributes that mark a root whole


def _since(fmt: str, first: str) -> bool:
    """Whether a cube of format ``fmt`` (``<FAMILY> v<N>: <kind>``) is of the version its
    kind's configuration class names as ``first`` (``SEALED_SINCE``, ``LAYOUT_SINCE``;
    ``SweepConf``'s for a kind this pipeline does not know, so that a damaged kind is still
    held to the seal) or later; False for any other format."""
    from ..config import SweepConf, sweeps

    head, _, kind = fmt.partition(": ")
    version = head.rsplit(" v", 1)[-1]
    if not head.startswith(FAMILY) or not version.isdigit():
        return False
    return int(version) >= getattr(sweeps().get(kind.strip(), SweepConf), first)


def _sealed_format(fmt: str) -> bool:
    """Whether a cube of format ``fmt`` is sealed once whole (earlier ones never were:
    they are refused as earlier formats, not as damaged)."""
    return _since(fmt, "SEALED_SINCE")


def _plain(value: Any) -> Any:
    """``value`` as JSON gives it back (numpy scalars as Python numbers, tuples as lists):
    what the store holds once it is written."""
    return json.loads(json.dumps(value, default=lambda o: o.item() if hasattr(o, "item") else o))


def seal_of(attrs: dict[str, Any]) -> dict[str, str]:
    """The digest of each attribute but the seal itself."""
    return {
        k: hashlib.sha256(json.dumps(v, sort_keys=True).encode()).hexdigest()[:16]
        for k, v in attrs.items()
        if k != SEAL
    }


def write_attrs(group: Any, updates: dict[str, Any]) -> None:
    """Write ``updates`` into the root ``group``'s attributes with their seal, in one write
    of its metadata.  The attributes are read from the store, not from ``group``'s copy in
    memory, and written through a handle of their own: a handle opened before another
    write would otherwise write its stale copy back beside a seal of the fresh one."""
    import zarr

    fresh = zarr.open_group(group.store, path=group.path, mode="r+", use_consolidated=False)
    updates = {k: _plain(v) for k, v in updates.items()}
    merged = {k: v for k, v in dict(fresh.attrs).items() if k != SEAL}
    merged.update(updates)
    # one write of the root's metadata: ``attrs.update`` would write it once per key (a
    # kill between those writes left an attribute beside the seal of its old value)
    fresh.update_attributes({**updates, SEAL: seal_of(merged)})


def check_seal(url: str, attrs: dict[str, Any]) -> None:
    """``StoreError`` naming the root attributes of a cube of ours that do not match their
    seal (changed, added or removed since they were written), or the seal missing from a
    root marked whole.  A root of another kind, or not yet sealed, passes."""
    sealed = attrs.get(SEAL)
    if sealed is None:
        if _sealed_format(str(attrs.get("format", ""))) and any(k in attrs for k in WHOLE):
            bad = [f"{SEAL} (missing)"]
        else:
            return
    elif not isinstance(sealed, dict):
        bad = [f"{SEAL} (not a mapping of digests)"]
    else:
        have = seal_of(attrs)
        bad = [
            k + (" (removed)" if k not in have else " (added)" if k not in sealed else "")
            for k in sorted(set(sealed) | set(have))
            if sealed.get(k) != have.get(k)
        ]
    if bad:
        shown = ", ".join(bad[:8]) + (" ..." if len(bad) > 8 else "")
        raise StoreError(
            f"`store` {url!r}: its root attributes do not match the digests written with "
            f"them (`{SEAL}`): {shown}; they were changed after they were written, so "
            "nothing is read from them and nothing is removed: restore the store's root "
            "zarr.json from a copy, or compute the cube anew (overwrite=true)"
        )


# The arrays' metadata sealed too: at the template's completion the root records a digest
# of each array's zarr.json (``layout``), its lengths along the axes that grow left out, so
# that a metadata file damaged, removed or edited afterwards (a dimension renamed, a codec,
# a fill value, a unit changed) is named before anything is read through it.
LAYOUT = "layout"
GROWING = ("design", "sample", "round")  # the axes along which an adaptive cube grows


def _static(meta: dict[str, Any]) -> dict[str, Any]:
    """An array's metadata as it stays once made: its lengths along GROWING axes left out."""
    dims = meta.get("dimension_names") or [None] * len(meta.get("shape", []))
    shape = [None if d in GROWING else n for d, n in zip(dims, meta.get("shape", []), strict=False)]
    return {**meta, "shape": shape}


def _meta_digest(meta: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(_static(meta), sort_keys=True).encode()).hexdigest()[:16]


def layout_of(url: str) -> dict[str, str]:
    """The digest of every array's metadata (by its name), read once the template is
    written: what the root's ``layout`` records."""
    import zarr

    root = zarr.open_group(url, mode="r", use_consolidated=False)
    fs, path = _fs(url)
    # the root's own arrays (a grid cube's completion record, in a group of its own, has
    # checks of its own: ``grid.read_record``)
    names = sorted(name for name, _ in root.arrays())
    files = [f"{path.rstrip('/')}/{n}/zarr.json" for n in names]
    return {n: _meta_digest(json.loads(b)) for n, b in zip(names, _cat(fs, files), strict=True)}


def _cat(fs, files: list[str]) -> list[bytes | BaseException]:
    """The files' contents in one batch of requests; an exception where one is missing."""
    if not files:
        return []
    got = fs.cat(files, on_error="return")
    if not isinstance(got, dict):  # fsspec answers one path with its bytes alone
        got = {files[0]: got}
    return [got.get(f, FileNotFoundError(f)) for f in files]


def _layout_format(fmt: str) -> bool:
    """Whether a cube of format ``fmt`` records its arrays' ``layout`` once whole."""
    return _since(fmt, "LAYOUT_SINCE")


def check_layout(url: str, attrs: dict[str, Any]) -> None:
    """``StoreError`` naming the first arrays whose metadata file is missing, unreadable or
    not as the root's (sealed) ``layout`` records it; a root not yet marked whole, or of an
    earlier format, passes."""
    recorded = attrs.get(LAYOUT)
    if recorded is None:
        if _layout_format(str(attrs.get("format", ""))) and any(k in attrs for k in WHOLE):
            raise StoreError(
                f"`store` {url!r}: its root marks the cube whole but records no `{LAYOUT}` "
                "of its arrays' metadata; restore the store's root zarr.json from a copy, "
                "or compute the cube anew (overwrite=true)"
            )
        return
    fs, path = _fs(url)
    names = sorted(recorded)
    files = [f"{path.rstrip('/')}/{n}/zarr.json" for n in names]
    fs.invalidate_cache()
    bad = _consolidated_damage(fs, path, recorded)
    for name, file, got in zip(names, files, _cat(fs, files), strict=True):
        if isinstance(got, BaseException):
            why = "missing" if isinstance(got, FileNotFoundError) else type(got).__name__
        else:
            try:
                meta = json.loads(got)
                why = None if _meta_digest(meta) == recorded[name] else "changed"
            except (ValueError, TypeError, AttributeError) as exc:
                why = f"unreadable: {type(exc).__name__}"
        if why is not None:
            bad.append(f"{file} ({why})")
    if bad:
        shown = ", ".join(bad[:4]) + (f" and {len(bad) - 4} more" if len(bad) > 4 else "")
        raise StoreError(
            f"`store` {url!r}: the metadata of its arrays is not as it was made: {shown}; "
            "nothing is read through it and nothing is removed: restore the files from a "
            "copy, or compute the cube anew (overwrite=true)"
        )


def _consolidated_damage(fs, path: str, recorded: dict[str, str]) -> list[str]:
    """The arrays whose copy in the root's consolidated metadata (what xarray reads) is not
    as the layout records them."""
    root = f"{path.rstrip('/')}/zarr.json"
    try:
        copies = (json.loads(fs.cat_file(root)).get("consolidated_metadata") or {}).get(
            "metadata", {}
        )
        return [
            f"{root} (its consolidated copy of {name!r} changed)"
            for name in sorted(recorded)
            if name in copies and _meta_digest(copies[name]) != recorded[name]
        ]
    except (ValueError, TypeError, AttributeError) as exc:
        return [f"{root} (its consolidated metadata unreadable: {type(exc).__name__})"]


def cube_meta(url: str) -> CubeMeta:
    """The cube's root attributes (``root_attrs``: checked against their seal), typed."""
    return CubeMeta.of(root_attrs(url))


def root_attrs(url: str) -> dict[str, Any]:
    """The root attributes, read from the store itself and checked against their seal
    (``check_seal``); empty where there is no Zarr root (a plain directory, a file).  A
    root that is there but cannot be read is a ``StoreError`` naming its file."""
    import zarr

    fs, path = _fs(url)
    file = f"{path.rstrip('/')}/zarr.json"
    if not fs.isfile(file):
        return {}
    try:
        attrs = dict(zarr.open_group(url, mode="r", use_consolidated=False).attrs)
    except Exception as exc:  # noqa: BLE001 - unreadable root: say which file
        raise StoreError(
            f"`store` {url!r} cannot be read: its root metadata {file} is damaged "
            f"({type(exc).__name__}: {exc}); restore it, or remove the store yourself "
            "(overwrite=true replaces only what it can tell is a cube)"
        ) from None
    check_seal(url, attrs)
    check_hash(url, attrs)
    return attrs


def check_hash(url: str, attrs: dict[str, Any]) -> None:
    """``StoreError`` if a cube's ``config_hash`` is not the digest of its recorded
    ``result_config`` (what names its default store and decides a resume)."""
    recorded, digest = attrs.get("result_config"), attrs.get("config_hash")
    if not isinstance(recorded, str) or not isinstance(digest, str):
        return  # not a cube of ours, or one without them: told apart elsewhere
    if hashlib.sha256(recorded.encode()).hexdigest() != digest:
        raise StoreError(
            f"`store` {url!r}: its `config_hash` is not the digest of its recorded "
            "`result_config`; one of them was changed after it was written, so nothing is "
            "read from them and nothing is removed: restore the store's root zarr.json "
            "from a copy, or compute the cube anew (overwrite=true)"
        )


def is_cube(url: str) -> bool:
    """True if ``url`` holds a store this pipeline made, of any format (its root says so)."""
    try:
        return str(root_attrs(url).get("format", "")).startswith(FAMILY)
    except StoreError:
        return False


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


def consolidated(url: str) -> bool:
    """True if the root holds consolidated metadata (read from the root file itself)."""
    fs, path = _fs(url)
    meta = json.loads(fs.cat_file(f"{path.rstrip('/')}/zarr.json"))
    return meta.get("consolidated_metadata") is not None


def report_dir_for(url: str) -> Path:
    """Where a cube's report goes by default: beside a local store; in the working
    directory for a store at a URL (an object store holds the cube, the report is for
    reading here)."""
    p = Path(url.rstrip("/").split("://", 1)[-1])
    return (p.parent if is_local(url) else Path.cwd()) / f"{p.stem}-report"


def check_writable_dir(where: Path, key: str) -> None:
    """``StoreError`` unless the directory ``where`` exists or can be made: the nearest
    existing path above it must be a directory this process can write into."""
    for above in [where, *where.parents]:
        if above.exists():
            if not above.is_dir():
                raise StoreError(
                    f"`{key}` {str(where)!r} cannot be made: {str(above)!r} is a file, not a "
                    f"directory; set {key} to a directory you can write"
                )
            if not os.access(above, os.W_OK | os.X_OK):
                raise StoreError(
                    f"`{key}` {str(where)!r} cannot be made: {str(above)!r} is not writable; "
                    f"set {key} to a directory you can write"
                )
            return
