"""Self-describing .npz cache entries, written atomically and verified on read: the machinery of
both caches (`bench.core.run_cache`, `bench.frontend.stream_cache`). An entry holds a SHA-256 of
every array; a damaged or wrong one is reported, removed and so made again by its caller."""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TypeVar

import numpy as np

CHECKSUM = "checksum"  # the entry's member holding the SHA-256 of all the others
# What numpy and zipfile raise on a damaged .npz: a broken archive, a short file, a bad deflate
# stream, a read error, a bad .npy header, a missing member; RuntimeError is zipfile's answer to a
# flag bit that now says "encrypted" (and, as NotImplementedError, "unsupported compression").
ENTRY_ERRORS = (zipfile.BadZipFile, EOFError, zlib.error, OSError, ValueError, KeyError, RuntimeError)
Arrays = Mapping[str, np.ndarray]
T = TypeVar("T")


def _checksum(arrays: Arrays) -> str:
    """SHA-256 of every array: its name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        value = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\0{value.dtype.str}\0{value.shape}\0".encode())
        h.update(value.tobytes())
    return h.hexdigest()


def write_entry(path: Path, arrays: Arrays) -> None:
    """Write `arrays` and their checksum to the .npz file `path`: into a temporary file of this
    writer's own in the same folder, then renamed into place (atomic), so a reader finds the old
    entry or the new one and never a part of either, however many write the same key."""
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {name: np.asarray(value) for name, value in arrays.items()}
    payload[CHECKSUM] = np.array(_checksum(payload))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # as open() would make it, not mkstemp's 0600
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **payload)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _verified(f) -> dict[str, np.ndarray]:
    """Every array of the .npz open as `f`, their checksum verified (else an ENTRY_ERRORS one)."""
    magic = f.read(4)
    if magic != b"PK\x03\x04":  # else numpy would call it pickled data and suggest unpickling
        raise ValueError("an empty file" if not magic else "not an .npz archive")
    f.seek(0)
    archive = np.load(f, allow_pickle=False)
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ValueError("not an .npz archive")
    with archive:
        arrays = {name: archive[name] for name in archive.files}
    if CHECKSUM not in arrays:
        raise ValueError("no checksum (written by an older version of the harness)")
    if str(arrays.pop(CHECKSUM)) != _checksum(arrays):
        raise ValueError("checksum mismatch: the arrays are not those written")
    return arrays


def read_entry(path: Path, parse: Callable[[Arrays], T], notes: list[str]) -> T | None:
    """What `parse` makes of the verified entry at `path`, or None where there is none to use:
    absent (a miss), or damaged or not what was asked for (`parse` raises ValueError or KeyError
    then): the reason is added to `notes` and the entry removed, so that the caller recomputes
    and rewrites it instead of failing on it again."""
    opened = None
    try:
        with open(path, "rb") as f:
            opened = os.fstat(f.fileno())
            return parse(_verified(f))
    except FileNotFoundError:
        return None
    except ENTRY_ERRORS as exc:
        reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    notes.append(f"{path}: {reason}; {_discard(path, opened)}")
    return None


def _discard(path: Path, opened: os.stat_result | None) -> str:
    """Remove the damaged entry read as `opened` from `path` (not a whole one a writer has put
    there since) and say what became of it."""
    try:
        now = os.stat(path)
        if opened is None or (now.st_dev, now.st_ino) == (opened.st_dev, opened.st_ino):
            path.unlink()
    except FileNotFoundError:
        pass
    except OSError as exc:
        return f"cannot remove it ({exc.strerror or exc}): delete it by hand"
    return "removed, it is made again"


def expect(arrays: Arrays, field: str, wanted: str) -> None:
    """Check that the entry's `field` is `wanted` (else ValueError naming both)."""
    stored = str(shaped(arrays, field, ()))
    if stored != wanted:
        raise ValueError(f"{field} is {stored!r}, not {wanted!r}")


def shaped(arrays: Arrays, field: str, shape: tuple[int, ...]) -> np.ndarray:
    """The entry's `field`, checked to have `shape` (-1: any length; else ValueError)."""
    value = arrays[field]
    if len(value.shape) != len(shape) or any(w not in (-1, s) for s, w in zip(value.shape, shape)):
        raise ValueError(f"{field} has shape {value.shape}, expected {shape}")
    return value


def _umask() -> int:
    """The process's file-creation mask (read by setting it, and put back at once)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask
