"""Run directories: refused when they hold anything but a previous run, replaced only when done.

A run directory holds ``config.json`` (the resolved config), ``metrics.json``, ``report.md``,
``figures/``, ``arrays.npz`` and the dataset; a marker file :data:`RUN_MARKER` identifies it, so
``--force`` can only ever replace a directory that ``softkoop run`` itself wrote.

A run is written into a fresh sibling directory (:func:`new_partial_run_dir`) and moved into
place only when it has finished (:func:`publish_run_dir`): a run that fails, is interrupted or
is killed never costs the previous run at the same path. Killed runs (SIGKILL, power loss) leave
their partial directory, named ``.<name>.partial-*`` next to the run directory, for inspection
or deletion; runs that fail with an exception remove theirs.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

__all__ = [
    "RUN_MARKER",
    "RunDirectoryExists",
    "check_run_dir",
    "new_partial_run_dir",
    "publish_run_dir",
    "discard_partial_run_dir",
]

RUN_MARKER = ".softkoop-run"


class RunDirectoryExists(FileExistsError):
    """The run directory exists and is not empty; pass ``force=True`` (``--force``)."""


def check_run_dir(path, *, force: bool = False) -> Path:
    """Check that a run may be written to ``path``, changing nothing; returns it as a Path.

    Allowed: a missing path, an empty directory, and (with ``force``) a directory carrying
    :data:`RUN_MARKER`. Anything else raises :class:`RunDirectoryExists` saying what to do.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise RunDirectoryExists(f"--out {str(p)!r} exists and is not a directory")
    if p.is_dir() and any(p.iterdir()):
        if not force:
            raise RunDirectoryExists(
                f"run directory {str(p)!r} already exists and is not empty; pass --force to replace it "
                "or choose another --out"
            )
        if not (p / RUN_MARKER).is_file():
            raise RunDirectoryExists(
                f"run directory {str(p)!r} is not empty and was not written by `softkoop run` (no "
                f"{RUN_MARKER} marker); refusing to delete it even with --force"
            )
    return p


def new_partial_run_dir(path) -> Path:
    """A new, empty, marked directory next to ``path`` (same file system, so the final move is a
    rename) that a run writes into until :func:`publish_run_dir`."""
    p = Path(path)
    parent = p.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{p.name}.partial-", dir=parent))
    (tmp / RUN_MARKER).write_text("written by softkoop run\n")
    return tmp


def publish_run_dir(partial, path, *, force: bool = False) -> Path:
    """Move the finished run ``partial`` to ``path``, replacing a previous run there.

    ``path`` is checked again (:func:`check_run_dir`: it may have changed while the run was
    going); if it is refused, the finished run stays at ``partial`` and the error says where.
    The previous run is renamed aside, the new one renamed into place, then the old one deleted,
    so at every moment one complete run exists under a known name.
    """
    src, dst = Path(partial), Path(path)
    try:
        check_run_dir(dst, force=force)
    except RunDirectoryExists as exc:
        raise RunDirectoryExists(f"{exc}; the finished run was left in {str(src)!r}") from None
    if dst.is_dir():
        old = Path(tempfile.mkdtemp(prefix=f".{dst.name}.old-", dir=dst.absolute().parent))
        os.replace(dst, old / dst.name)
        os.replace(src, dst)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(src, dst)
    return dst


def discard_partial_run_dir(partial) -> None:
    """Delete an unfinished run's directory (only one that :func:`new_partial_run_dir` made)."""
    p = Path(partial)
    if p.is_dir() and (p / RUN_MARKER).is_file() and ".partial-" in p.name:
        shutil.rmtree(p, ignore_errors=True)
