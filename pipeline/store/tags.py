"""Each chunk bound to its place: a tag, a digest of the chunk's key and its bytes, carried
inside the chunk, so that a chunk copied over another (of the same size, decoding and
passing its CRC-32C) is found.

Every chunk of a cube is compressed by zstd, then checksummed by CRC-32C (``schema._codecs``).
The tag rides in a zstd *skippable frame* after the compressed frame, within the bytes the
CRC-32C covers: every zstd decoder passes over such a frame, so plain Zarr and xarray read
the chunk as ever, while ``damage`` checks the tag against the key it is read from.  Every
write of a cube goes through ``Tagging``, a Zarr store that tags each chunk it is given."""

from __future__ import annotations

import hashlib
import struct
from typing import Any

import google_crc32c
from zarr.abc.store import Store
from zarr.core.buffer import Buffer
from zarr.storage import WrapperStore

from ..location import is_local, normalize

_ZSTD = b"\x28\xb5\x2f\xfd"  # a zstd frame's magic number, as stored
_SKIPPABLE = 0x184D2A5B  # one of zstd's skippable-frame magic numbers
_MARK = b"vrdo"
_DIGEST = 16
_FRAME = 8 + len(_MARK) + _DIGEST  # magic, length, mark, digest


def _digest(key: str, body: bytes) -> bytes:
    return hashlib.sha256(key.encode() + b"\0" + body).digest()[:_DIGEST]


def _crc(data: bytes) -> bytes:
    return struct.pack("<I", google_crc32c.value(data))


def tag(key: str, chunk: bytes) -> bytes:
    """``chunk`` (zstd frame, then its CRC-32C) with the tag of ``key`` inserted before the
    CRC-32C, which is computed again; bytes of another form pass unchanged."""
    body, crc = chunk[:-4], chunk[-4:]
    if not body.startswith(_ZSTD) or _crc(body) != crc:
        return chunk
    frame = struct.pack("<II", _SKIPPABLE, len(_MARK) + _DIGEST) + _MARK + _digest(key, body)
    return body + frame + _crc(body + frame)


def damage(key: str, stored: bytes) -> str | None:
    """Why the chunk ``stored`` at ``key`` is not the chunk written there, in a few words;
    None if it is."""
    if len(stored) < 4 + _FRAME + len(_ZSTD):
        return "cut short"
    inner, crc = stored[:-4], stored[-4:]
    if _crc(inner) != crc:
        return "fails its checksum"
    body, frame = inner[:-_FRAME], inner[-_FRAME:]
    head = struct.pack("<II", _SKIPPABLE, len(_MARK) + _DIGEST) + _MARK
    if not frame.startswith(head):
        return "no tag of its place"
    if frame[len(head) :] != _digest(key, body):
        return "another place's chunk, by its tag"
    return None


class Tagging(WrapperStore):
    """A Zarr store that tags each chunk written through it with its key (``tag``); the
    metadata documents pass unchanged."""

    @staticmethod
    def _tagged(key: str, value: Buffer) -> Buffer:
        if key.endswith("zarr.json"):
            return value
        return value.from_bytes(tag(key, value.to_bytes()))

    async def set(self, key: str, value: Buffer) -> None:
        await self._store.set(key, self._tagged(key, value))

    async def set_if_not_exists(self, key: str, value: Buffer) -> None:
        await self._store.set_if_not_exists(key, self._tagged(key, value))


def writing(url: str) -> Store:
    """The store at ``url`` (a local path or an fsspec URL) for writing, through
    ``Tagging``."""
    from zarr.storage import FsspecStore, LocalStore

    inner: Any = LocalStore(normalize(url)) if is_local(url) else FsspecStore.from_url(url)
    return Tagging(inner)
