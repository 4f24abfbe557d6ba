"""On-disk layout of a dataset and its crash-safe commit protocol.

::

    DIR/
      manifest.json         written once, atomically, before any data: resolved config, its hash,
                            softkoop version, shapes, sample time, seeds, chunk layout
      arrays.zarr/          zarr v3 group: t (T+1,), y (N, T+1, p), u (N, T, m)[, state (N, T+1, ...)]
                            chunked along trajectories with ``chunk_size`` trajectories per chunk;
                            each chunk is zstd-compressed then sealed by zarr's ``crc32c`` codec,
                            so zarr itself refuses a chunk whose bytes changed
      commits/chunk-000042.json
                            the commit record of chunk 42, written last (CRC-32 of its data)
      COMPLETE              written when every chunk is committed

Commit protocol (per chunk): write the chunk's zarr pieces (zarr's LocalStore writes each file to
a temporary name and renames it), fsync them, then write the commit record to a temporary file,
fsync, ``os.replace`` it into ``commits/`` and fsync the directory. A chunk without its record
does not exist for readers and is recomputed on resume, so a process killed at any instant (even
SIGKILL between two arrays of one chunk) never leaves a partial chunk that reads as complete.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import shutil
import tempfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "DatasetMismatchError",
    "IncompleteDatasetError",
    "CorruptChunkError",
    "atomic_write_json",
    "read_json",
    "manifest_path",
    "commit_path",
    "complete_path",
    "arrays_path",
    "committed_chunks",
    "commit_records",
    "checksum",
    "check_writable",
    "check_free_space",
]

FORMAT = "softkoop-dataset"
FORMAT_VERSION = 1


class DatasetMismatchError(ValueError):
    """The output directory holds a dataset made from a different config; nothing was written."""


class IncompleteDatasetError(RuntimeError):
    """The dataset has uncommitted chunks (generation was interrupted); resume it or pass allow_partial."""


class CorruptChunkError(ValueError):
    """A committed chunk is missing, unreadable or fails its checksum; the data is not returned.

    Attributes ``array`` (e.g. ``'y'``), ``chunk`` (index) and ``trajectories`` (``(start, stop)``)
    name the damaged piece.
    """

    def __init__(self, message: str, *, array: str, chunk: int, trajectories: tuple[int, int]):
        super().__init__(message)
        self.array = array
        self.chunk = chunk
        self.trajectories = trajectories


def manifest_path(root: Path) -> Path:
    return Path(root) / "manifest.json"


def arrays_path(root: Path) -> Path:
    return Path(root) / "arrays.zarr"


def commit_path(root: Path, chunk: int) -> Path:
    return Path(root) / "commits" / f"chunk-{chunk:06d}.json"


def complete_path(root: Path) -> Path:
    return Path(root) / "COMPLETE"


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # some filesystems do not allow opening directories
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_file(path: Path) -> None:
    """Flush a file's data to stable storage (a no-op if it vanished)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_json(path: Path, payload: Any) -> None:
    """Write JSON to ``path`` so that readers see either the old file or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(payload, fh, indent=1, sort_keys=True, allow_nan=False)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)


def read_json(path: Path) -> Any:
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def checksum(*arrays: np.ndarray) -> int:
    """CRC-32 over the float64 bytes of ``arrays`` (detects torn or foreign chunk data)."""
    crc = 0
    for a in arrays:
        crc = zlib.crc32(np.ascontiguousarray(a, dtype=np.float64).tobytes(), crc)
    return crc


def commit_records(root: Path, config_hash: str) -> dict[int, dict]:
    """The commit records that exist and belong to ``config_hash``, by chunk index."""
    out: dict[int, dict] = {}
    cdir = Path(root) / "commits"
    if not cdir.is_dir():
        return out
    for p in cdir.glob("chunk-*.json"):
        try:
            rec = read_json(p)
        except (OSError, ValueError):  # unreadable record: treat the chunk as not committed
            continue
        if isinstance(rec, dict) and rec.get("config_hash") == config_hash:
            out[int(rec["chunk"])] = rec
    return out


def committed_chunks(root: Path, config_hash: str) -> set[int]:
    """Indices of chunks whose commit record exists and belongs to ``config_hash``."""
    return set(commit_records(root, config_hash))


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def check_writable(root: Path) -> None:
    """Create ``root`` if needed and prove it is writable (before any simulation starts).

    Raises
    ------
    PermissionError, OSError
        With a message naming the directory.
    """
    root = Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=root, prefix=".write-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise type(exc)(
            exc.errno,
            f"out: cannot write the dataset directory {str(root)!r} ({exc.strerror}); "
            "choose a writable location",
        ) from None


def check_free_space(root: Path, needed_bytes: int) -> None:
    """Raise ``OSError(ENOSPC)`` before any work if ``root``'s filesystem lacks ``needed_bytes``."""
    free = shutil.disk_usage(root).free
    if free < needed_bytes:
        raise OSError(
            errno.ENOSPC,
            f"out: {str(root)!r} has {free / 1e6:.1f} MB free but the dataset needs about "
            f"{needed_bytes / 1e6:.1f} MB (uncompressed); free space or choose another directory",
        )
