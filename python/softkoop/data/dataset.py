"""Read a generated dataset lazily: metadata, train/validation splits as arrays or iterators.

Arrays stay on disk (zarr) until sliced. Only committed chunks (see :mod:`softkoop.data.store`)
are ever exposed: an interrupted dataset raises :class:`IncompleteDatasetError` on open unless
``allow_partial=True``, in which case the splits contain only the committed trajectories.

Every read through :meth:`Dataset.load` / :meth:`Dataset.iter_batches` decodes whole storage
chunks and compares each with the CRC-32 its commit record stores (one ``zlib.crc32`` pass over
the decoded bytes, cheap next to the zstd decompression), so a flipped, truncated, deleted or
foreign chunk raises :class:`~softkoop.data.store.CorruptChunkError` naming the chunk and its
trajectories instead of returning wrong numbers or NaN. Datasets written by this version also
carry zarr's ``crc32c`` codec in their arrays' codec pipeline, which guards the lazy arrays
(:attr:`Dataset.y`, :meth:`Dataset.to_dask`) as well; datasets written before without it still
load, checked by their commit records as above.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from . import store

__all__ = ["Dataset", "Trajectories", "open_dataset"]

SPLITS = ("train", "validation", "all")


@dataclass(frozen=True)
class Trajectories:
    """A set of trajectories in memory.

    Attributes
    ----------
    index
        (B,) trajectory indices in the dataset.
    t
        (T+1,) sample times, s (t[0] = 0).
    y
        (B, T+1, p) outputs (tracking-point coordinates, m, lab frame as the model defines them).
    u
        (B, T, m) inputs in [-1, 1]; ``u[:, k]`` is held over [t_k, t_{k+1}).
    state
        Full simulator state when recorded, else ``None``: a dict of (B, T+1, ...) arrays; for
        rods ``positions`` (nodes, 3) [m], ``velocities`` (nodes, 3) [m/s] and ``directors``
        (elements, 3, 3) (rows d1, d2, d3), per rod for grids (see softkoop.rod.SimResult).
    """

    index: np.ndarray
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    state: dict | None = None

    def __len__(self) -> int:
        return len(self.index)

    def aligned_inputs(self) -> np.ndarray:
        """Inputs padded to one row per output sample: (B, T+1, m).

        For APIs that take ``U[i][k]`` at the same instants as ``Y[i][k]`` (e.g. ``softkoop.EDMD``).
        The extra last row repeats ``u[:, T-1]``; it never enters a snapshot pair because there is
        no output after ``y[:, T]``.
        """
        return np.concatenate([self.u, self.u[:, -1:]], axis=1)


class Dataset:
    """A dataset directory written by :func:`softkoop.data.generate` (use :func:`open_dataset`)."""

    def __init__(self, path: str | Path, *, allow_partial: bool = False):
        import zarr

        self.path = Path(path)
        mpath = store.manifest_path(self.path)
        if not mpath.is_file():
            raise FileNotFoundError(
                f"path: {str(self.path)!r} is not a softkoop dataset (no manifest.json)"
            )
        try:
            self.manifest: dict = store.read_json(mpath)
        except (
            OSError,
            ValueError,
        ) as exc:  # ValueError covers JSONDecodeError and UnicodeDecodeError
            raise ValueError(
                f"path: {str(mpath)!r} is unreadable or not valid JSON ({type(exc).__name__}: {exc}); the dataset's "
                "manifest is corrupt: restore it from a copy, or regenerate the dataset into a new directory"
            ) from None
        if not isinstance(self.manifest, dict) or self.manifest.get("format") != store.FORMAT:
            raise ValueError(f"path: {str(mpath)!r} is not a {store.FORMAT} manifest")
        if self.manifest.get("format_version") != store.FORMAT_VERSION:
            raise ValueError(
                f"path: dataset format version {self.manifest.get('format_version')} is not supported "
                f"(this softkoop reads version {store.FORMAT_VERSION})"
            )
        try:
            self._group = zarr.open_group(str(store.arrays_path(self.path)), mode="r")
        except FileNotFoundError:  # killed between writing the manifest and creating the arrays
            raise store.IncompleteDatasetError(
                f"path: dataset {str(self.path)!r} has no data yet; re-run the same `softkoop data generate` "
                "command to resume"
            ) from None
        records = store.commit_records(self.path, self.manifest["config_hash"])
        self._records = {c: rec for c, rec in records.items() if c < self.n_chunks}
        self.committed_chunks = sorted(self._records)
        self.complete = (
            store.complete_path(self.path).is_file() and len(self.committed_chunks) == self.n_chunks
        )
        if not self.complete and not allow_partial:
            raise store.IncompleteDatasetError(
                f"path: dataset {str(self.path)!r} is incomplete ({len(self.committed_chunks)} of {self.n_chunks} "
                "chunks committed); re-run the same `softkoop data generate` command to resume, or open it with "
                "allow_partial=True to read only the committed trajectories"
            )
        mask = np.zeros(self.n_trajectories, dtype=bool)
        cs = self.manifest["chunk_size"]
        for c in self.committed_chunks:
            mask[c * cs : (c + 1) * cs] = True
        self._available = mask

    # --- metadata -------------------------------------------------------------------------
    @property
    def config(self) -> dict:
        """The resolved generation config."""
        return self.manifest["config"]

    @property
    def n_trajectories(self) -> int:
        return int(self.manifest["n_trajectories"])

    @property
    def n_chunks(self) -> int:
        return int(self.manifest["n_chunks"])

    @property
    def n_steps(self) -> int:
        """Input samples T per trajectory (outputs have T + 1)."""
        return int(self.manifest["n_steps"])

    @property
    def sample_dt(self) -> float:
        """Sample time Ts, s."""
        return float(self.manifest["sample_dt"])

    @property
    def n_inputs(self) -> int:
        return int(self.manifest["n_inputs"])

    @property
    def n_outputs(self) -> int:
        return int(self.manifest["n_outputs"])

    @property
    def has_state(self) -> bool:
        return "state" in self._group

    @property
    def state_fields(self) -> list[str]:
        """Names of the recorded state arrays (empty if the state was not recorded)."""
        return sorted(self._group["state"].array_keys()) if self.has_state else []

    @property
    def t(self) -> np.ndarray:
        """(T+1,) sample times, s."""
        return self._group["t"][:]

    # --- lazy arrays ------------------------------------------------------------------------
    @property
    def y(self):
        """Lazy (N, T+1, p) outputs (a zarr array: slicing reads from disk). Uncommitted rows are NaN;
        prefer :meth:`indices`/:meth:`load`, which only touch committed trajectories."""
        return self._group["y"]

    @property
    def u(self):
        """Lazy (N, T, m) inputs (zarr array)."""
        return self._group["u"]

    @property
    def state(self) -> dict | None:
        """Lazy state arrays {name: zarr array (N, T+1, ...)} or ``None`` if not recorded."""
        return {k: self._group[f"state/{k}"] for k in self.state_fields} if self.has_state else None

    def to_dask(self, name: str = "y"):
        """The named array ('y', 'u' or 'state/<field>') as a dask array (chunks = storage chunks)."""
        import dask.array as da

        allowed = ["y", "u", *(f"state/{k}" for k in self.state_fields)]
        if name not in allowed:
            raise ValueError(f"name: expected one of {', '.join(map(repr, allowed))}, got {name!r}")
        return da.from_zarr(self._group[name])

    # --- splits -----------------------------------------------------------------------------
    def indices(self, split: str = "train") -> np.ndarray:
        """Committed trajectory indices of ``split`` ('train', 'validation' or 'all')."""
        if split not in SPLITS:
            raise ValueError(
                f"split: expected one of {', '.join(map(repr, SPLITS))}, got {split!r}"
            )
        lo, hi = (0, self.n_trajectories) if split == "all" else self.manifest["split"][split]
        idx = np.arange(lo, hi)
        return idx[self._available[lo:hi]]

    def _array_names(self) -> list[str]:
        return ["y", "u", *(f"state/{k}" for k in self.state_fields)]

    def _chunk(self, name: str, chunk: int) -> np.ndarray:
        """The whole committed storage chunk ``chunk`` of array ``name``, checked against its record.

        Raises CorruptChunkError if the chunk file is missing, cannot be decoded (zstd or zarr's
        crc32c codec refuse it) or its CRC-32 differs from the commit record's.
        """
        rec = self._records[chunk]
        start, stop = int(rec["start"]), int(rec["stop"])
        arr = self._group[name]

        def corrupt(what: str) -> store.CorruptChunkError:
            return store.CorruptChunkError(
                f"path: dataset {str(self.path)!r}, array {name!r}, chunk {chunk} (trajectories {start}..{stop - 1}) "
                f"{what}; the stored data is damaged: regenerate the dataset into a new directory (or delete "
                f"commits/chunk-{chunk:06d}.json and re-run the same `softkoop data generate` command to recompute "
                "that chunk)",
                array=name,
                chunk=chunk,
                trajectories=(start, stop),
            )

        key = arr.metadata.encode_chunk_key((chunk,) + (0,) * (arr.ndim - 1))
        # zarr writes no file for a chunk without elements (e.g. u of a system without inputs).
        if np.prod(arr.shape[1:]) > 0 and not (store.arrays_path(self.path) / name / key).is_file():
            raise corrupt(f"is missing on disk ({name}/{key})")
        try:
            block = arr[start:stop]
        except Exception as exc:  # zstd / crc32c codec errors have no common type
            raise corrupt(f"cannot be decoded ({type(exc).__name__}: {exc})") from None
        crc = rec.get("crc32", {}).get(name)
        if crc is not None and store.checksum(block) != crc:
            raise corrupt("does not match the CRC-32 of its commit record")
        return block

    def _read(self, idx: np.ndarray) -> Trajectories:
        idx = np.asarray(idx, dtype=np.int64)
        if idx.size == 0:
            T, p, m = self.n_steps, self.n_outputs, self.n_inputs
            state = None
            if self.has_state:
                state = {
                    k: np.empty((0, *self._group[f"state/{k}"].shape[1:]))
                    for k in self.state_fields
                }
            return Trajectories(idx, self.t, np.empty((0, T + 1, p)), np.empty((0, T, m)), state)
        # Whole storage chunks are decoded anyway; each is checked once, then its rows are picked
        # (idx may be in any order, e.g. shuffled batches).
        cs = int(self.manifest["chunk_size"])
        owner = idx // cs
        chunks = np.unique(owner)

        def gather(name: str) -> np.ndarray:
            out = None
            for c in chunks:
                block = self._chunk(name, int(c))
                if out is None:
                    out = np.empty((idx.size, *block.shape[1:]), dtype=block.dtype)
                sel = owner == c
                out[sel] = block[idx[sel] - int(c) * cs]
            return out

        state = {k: gather(f"state/{k}") for k in self.state_fields} if self.has_state else None
        return Trajectories(idx, self.t, gather("y"), gather("u"), state)

    def load(self, split: str = "train") -> Trajectories:
        """Read a whole split into memory."""
        return self._read(self.indices(split))

    @property
    def train(self) -> Trajectories:
        """The training split in memory (shortcut for ``load('train')``)."""
        return self.load("train")

    @property
    def validation(self) -> Trajectories:
        """The validation split in memory."""
        return self.load("validation")

    def iter_batches(
        self,
        split: str = "train",
        batch_size: int = 32,
        *,
        shuffle: bool = False,
        seed: int | None = None,
    ) -> Iterator[Trajectories]:
        """Yield the split in batches of ``batch_size`` trajectories, reading each from disk on demand.

        With ``shuffle``, the order is a permutation drawn from ``seed`` (the last batch may be smaller).
        """
        from softkoop._validation import positive_int

        batch_size = positive_int(batch_size, "batch_size")
        idx = self.indices(split)
        if shuffle:
            idx = np.random.default_rng(seed).permutation(idx)
        for s in range(0, len(idx), batch_size):
            yield self._read(idx[s : s + batch_size])

    # --- integrity --------------------------------------------------------------------------
    def verify(self) -> list[int]:
        """Re-read every committed chunk of every array and check it (see :meth:`_chunk`).

        Returns the sorted list of chunks that are missing, undecodable or whose CRC-32 differs
        from the commit record (empty = all good); it never raises for a damaged chunk.
        """
        bad = []
        for c in self.committed_chunks:
            for name in self._array_names():
                try:
                    self._chunk(name, c)
                except store.CorruptChunkError:
                    bad.append(c)
                    break
        return bad

    def info(self) -> dict:
        """A JSON-able summary (what ``softkoop data info`` prints)."""
        m = self.manifest
        return {
            "path": str(self.path),
            "complete": self.complete,
            "committed_chunks": len(self.committed_chunks),
            "n_chunks": self.n_chunks,
            "n_trajectories": self.n_trajectories,
            "n_train": int(m["n_train"]),
            "n_validation": int(m["n_validation"]),
            "available_train": int(len(self.indices("train"))),
            "available_validation": int(len(self.indices("validation"))),
            "n_steps": self.n_steps,
            "sample_dt": self.sample_dt,
            "duration_s": self.n_steps * self.sample_dt,
            "n_inputs": self.n_inputs,
            "n_outputs": self.n_outputs,
            "state_shapes": m.get("state_shapes"),
            "system": m["config"]["system"],
            "schedule": m["config"]["schedule"],
            "root_seed": m["seeds"]["root_seed"],
            "softkoop_version": m["softkoop_version"],
            "created": m["created"],
            "config_hash": m["config_hash"],
        }

    def __repr__(self) -> str:
        status = (
            "complete"
            if self.complete
            else f"partial {len(self.committed_chunks)}/{self.n_chunks} chunks"
        )
        return (
            f"Dataset({str(self.path)!r}, {self.n_trajectories} trajectories x {self.n_steps} steps, "
            f"p={self.n_outputs}, m={self.n_inputs}, {status})"
        )


def open_dataset(path: str | Path, *, allow_partial: bool = False) -> Dataset:
    """Open a dataset directory for lazy reading.

    Parameters
    ----------
    path
        Directory written by :func:`softkoop.data.generate`.
    allow_partial
        Open an interrupted dataset and expose only its committed trajectories.

    Raises
    ------
    FileNotFoundError
        ``path`` is not a dataset.
    IncompleteDatasetError
        Some chunks are not committed and ``allow_partial`` is false.
    """
    return Dataset(path, allow_partial=allow_partial)
