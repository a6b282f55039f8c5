"""One run at a time per store: an operating system's file lock beside a local store, a
lease object beside one at a URL (S3), renewed by a thread and written with S3's
conditional requests."""

from __future__ import annotations

import contextlib
import json
import os
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..location import is_local
from .base import StoreError, _fs


def _busy(url: str, holder: str, reader: bool, since: str = "") -> StoreError:
    if reader:
        return StoreError(
            f"`store` {url!r} is being written by a running study ({holder}{since}); report "
            "or export it once that has finished"
        )
    return StoreError(
        f"`store` {url!r} is in use by another run ({holder}{since}); wait for it to "
        "finish, or choose another store"
    )


@contextlib.contextmanager
def exclusive(url: str, *, reader: bool = False) -> Iterator[None]:
    """Hold the store for one run: a second run on the same local store is refused with
    ``StoreError`` naming the holder.  The operating system's file lock (flock) on a file
    beside the store is released when its process ends, however it ends, so a killed run
    never leaves the store locked.  A store at a URL (S3) is held by a lease beside it
    (``lease``).  A ``reader`` (a report, an export) holds a local store the same way, so
    that no study writes it meanwhile; at a URL it takes no lease (it may have no right to
    write there) and is refused while a run's lease is fresh."""
    if not is_local(url):
        if reader:
            _refuse_if_leased(url)
            yield
            return
        with lease(url):
            yield
        return
    import fcntl

    # the store's real path: two names of one store (a symlink) take one lock
    path = Path(os.path.realpath(url))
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
        fh = open(lock_path, "a+")  # closed by the with below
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
            raise _busy(url, holder, reader) from None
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
# A run whose last renewal began longer ago than this stops writing: the lease it holds
# (stale LEASE_SECONDS after that renewal reached the object store) has a third of its
# length left, for the write in flight
OVERDUE_SECONDS = LEASE_SECONDS * 2 / 3


class _Held:
    """This process's lease on a store: lost once another run holds it, and renewed at
    (by the monotonic clock, which runs on while the process is stopped) the start of the
    last renewal the object store accepted."""

    def __init__(self) -> None:
        self.lost = threading.Event()
        self.renewed = time.monotonic()

    def overdue(self) -> float:
        """Seconds since the last renewal began, if that is past OVERDUE_SECONDS; else 0."""
        since = time.monotonic() - self.renewed
        return since if since > OVERDUE_SECONDS else 0.0


_LEASES: dict[str, _Held] = {}  # url -> this process's lease on it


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
    holder, or whose last renewal began more than ``OVERDUE_SECONDS`` ago (renewals that
    fail, or a process stopped past its lease), has lost it: its next write raises
    ``LeaseLost`` and the run stops while its lease has a third of its length left.  The
    ETag a renewal goes on is the one its own PUT answered, never one read afterwards
    (that could be another run's, taken over in between)."""
    import fsspec.asyn

    fs, file = _lease_file(url)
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
        if not conditional:
            fs.pipe_file(file, body, **match)
            return None
        # s3fs's own PUT (its synchronous pipe_file creates by looking first, and answers
        # nothing): one conditional request, whose answer gives the ETag
        answer = fsspec.asyn.sync(fs.loop, fs._pipe_file, file, body, **match)
        fs.invalidate_cache()
        return answer["ETag"]

    def refuse(held: dict[str, Any], age: float) -> None:
        raise StoreError(
            f"`store` {url!r} is in use by another run ({held.get('holder', 'unknown')}; "
            f"its lease {file} was renewed {age:.0f} s ago); wait for it to finish, or "
            f"choose another store (a lease not renewed for {LEASE_SECONDS:.0f} s is free)"
        )

    began = time.monotonic()
    try:
        etag = _acquire(fs, file, read, put, refuse, conditional)
    except OSError as exc:  # no such bucket, no permission, no endpoint
        raise StoreError(
            f"`store` {url!r} cannot be used: its lease {file} cannot be "
            f"written ({type(exc).__name__}: {exc}); check the bucket and the "
            "AWS_* environment variables"
        ) from None
    held = _LEASES[url] = _Held()
    held.renewed = began
    lost = held.lost
    stop = threading.Event()

    def renew() -> None:
        nonlocal etag
        while not stop.wait(RENEW_SECONDS):
            began = time.monotonic()
            try:
                etag = put(IfMatch=etag) if conditional else put()
                held.renewed = began
            except FileExistsError:
                lost.set()  # another run holds it now
                return
            except Exception:  # noqa: BLE001 - a missed renewal is retried, within limits
                if conditional and _precondition_failed(sys.exc_info()[1]):
                    lost.set()
                    return
            if held.overdue():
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


def _lease_file(url: str) -> tuple[Any, str]:
    """The filesystem and the lease object of the store at ``url``: one per store, however
    its URL is spelled (doubled or trailing slashes)."""
    fs, path = _fs(url)
    lead = "/" if path.startswith("/") else ""
    return fs, lead + "/".join(p for p in path.split("/") if p) + ".lock"


def _age(info: dict[str, Any]) -> float:
    """Seconds since the object store last wrote the object ``info`` describes."""
    import datetime

    stamp = info.get("LastModified") or info.get("mtime") or info.get("created")
    if isinstance(stamp, datetime.datetime):
        stamp = stamp.timestamp()
    return time.time() - float(stamp) if stamp is not None else float("inf")


def _refuse_if_leased(url: str) -> None:
    """``StoreError`` if a run holds the store at ``url`` by a lease renewed within
    ``LEASE_SECONDS`` (read only: nothing is written)."""
    fs, file = _lease_file(url)
    fs.invalidate_cache()
    try:
        info = fs.info(file)
        holder = json.loads(fs.cat_file(file)).get("holder", "unknown")
    except FileNotFoundError:
        return
    except ValueError:
        holder = "unknown"
    age = _age(info)
    if age < LEASE_SECONDS:
        raise _busy(url, holder, True, f"; its lease was renewed {age:.0f} s ago")


def _precondition_failed(exc: BaseException | None) -> bool:
    return exc is not None and "pre-condition" in str(exc).lower()


def _acquire(fs, file: str, read, put, refuse, conditional: bool) -> str | None:
    """Take the lease: create it if absent, take it over if stale; return its ETag."""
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
    age = _age(info)
    if age < LEASE_SECONDS:
        refuse(held, age)
    if not conditional:
        return put()
    try:
        return put(IfMatch=info.get("ETag"))  # exactly one of several takers wins
    except Exception as exc:  # another taker was first
        if _precondition_failed(exc) or isinstance(exc, FileExistsError):
            again = read() or ({}, {})
            refuse(again[0], 0.0)
        raise


def check_lease(url: str) -> None:
    """Raise ``LeaseLost`` if this process held a lease on ``url`` and has lost it."""
    held = _LEASES.get(url)
    if held is None:
        return
    if late := held.overdue():
        held.lost.set()
        raise LeaseLost(
            f"`store` {url!r}: this run's lease on the store was last renewed {late:.0f} s "
            f"ago, past {OVERDUE_SECONDS:.0f} s of its {LEASE_SECONDS:.0f} s (the process "
            "was stopped, or the object store did not answer), so it stopped writing, "
            "keeping what it recorded; another run may hold the store by now: run the same "
            "command again once none does"
        )
    if held.lost.is_set():
        raise LeaseLost(
            f"`store` {url!r}: this run lost its lease on the store (another run took it "
            "over, or it could not be renewed); it stopped, keeping what it recorded: run "
            "the same command again when the other has finished"
        )
