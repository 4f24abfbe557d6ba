"""Damaged datasets are refused on read, listed by verify(), and reported by `softkoop data info`."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from helpers.data_standin import standin_config

from softkoop.cli import main
from softkoop.data import CorruptChunkError, generate, open_dataset
from softkoop.data import store

CHUNK = "arrays.zarr/y/c/3/0/0"  # chunk 3 of y: trajectories 6 and 7 (train) with chunk_size 2


def _make(tmp_path, name="ds"):
    root = tmp_path / name
    generate(standin_config(chunk_size=2), root, progress=False)
    return root


def _flip_two_bytes(path):
    raw = bytearray(path.read_bytes())
    mid = len(raw) // 2
    raw[mid] ^= 0xFF
    raw[mid + 1] ^= 0x55
    path.write_bytes(bytes(raw))


def _strip_crc32c_codec(root):
    """Rewrite the arrays as the previous format did (zstd only, no crc32c codec)."""
    import zarr

    src = zarr.open_group(str(root / "arrays.zarr"), mode="r")
    data = {k: src[k][:] for k in ("t", "y", "u")}
    chunks = {k: src[k].chunks for k in data}
    assert any(type(c).__name__ == "Crc32cCodec" for c in src["y"].metadata.codecs)
    shutil.rmtree(root / "arrays.zarr")
    g = zarr.open_group(str(root / "arrays.zarr"), mode="a")
    for k, v in data.items():
        a = g.create_array(k, shape=v.shape, chunks=chunks[k], dtype="float64", fill_value=np.nan)
        a[:] = v
    assert not any(type(c).__name__ == "Crc32cCodec" for c in g["y"].metadata.codecs)


@pytest.mark.parametrize("old_format", [False, True], ids=["crc32c-codec", "record-crc-only"])
def test_flipped_bytes_raise_naming_chunk_and_trajectories(tmp_path, old_format):
    root = _make(tmp_path)
    good = open_dataset(root).train.y
    if old_format:
        _strip_crc32c_codec(root)
        np.testing.assert_array_equal(
            open_dataset(root).train.y, good
        )  # an old dataset still loads
    _flip_two_bytes(root / CHUNK)
    ds = open_dataset(root)
    with pytest.raises(
        CorruptChunkError, match=r"array 'y', chunk 3 \(trajectories 6\.\.7\)"
    ) as info:
        ds.train
    assert (info.value.array, info.value.chunk, info.value.trajectories) == ("y", 3, (6, 8))
    with pytest.raises(CorruptChunkError):
        list(ds.iter_batches("train", batch_size=3, shuffle=True, seed=1))
    # Chunks that are intact stay readable, and verify() lists the damaged one.
    np.testing.assert_array_equal(ds._read(np.arange(6)).y, good[:6])
    assert ds.verify() == [3]


def test_lazy_array_is_guarded_by_the_crc32c_codec(tmp_path):
    root = _make(tmp_path)
    _flip_two_bytes(root / CHUNK)
    ds = open_dataset(root)
    with pytest.raises(Exception, match="(?i)checksum|crc"):
        ds.y[6:8]
    np.testing.assert_array_equal(ds.y[0:2], ds._read(np.arange(2)).y)


def test_deleted_chunk_raises_instead_of_reading_nan(tmp_path):
    root = _make(tmp_path)
    (root / CHUNK).unlink()
    ds = open_dataset(root)
    with pytest.raises(
        CorruptChunkError, match=r"chunk 3 \(trajectories 6\.\.7\) is missing on disk"
    ):
        ds.load("all")
    assert ds.verify() == [3]


def test_truncated_chunk_is_listed_by_verify_and_cli(tmp_path, capsys):
    root = _make(tmp_path)
    p = root / "arrays.zarr/u/c/1/0/0"
    p.write_bytes(p.read_bytes()[:7])
    assert open_dataset(root).verify() == [1]
    assert main(["data", "info", str(root), "--json", "--verify"]) == 1
    assert json.loads(capsys.readouterr().out)["corrupt_chunks"] == [1]
    with pytest.raises(CorruptChunkError, match="array 'u', chunk 1 .* cannot be decoded"):
        open_dataset(root).train


def test_partial_dataset_reads_only_committed_chunks_and_verifies(tmp_path):
    root = _make(tmp_path)
    (root / "COMPLETE").unlink()
    store.commit_path(root, 2).unlink()
    part = open_dataset(root, allow_partial=True)
    np.testing.assert_array_equal(part.indices("train"), [0, 1, 2, 3, 6, 7, 8, 9])
    assert part.train.y.shape[0] == 8 and np.isfinite(part.train.y).all()
    assert part.verify() == []


def test_corrupt_manifest_gives_a_clear_error(tmp_path, capsys):
    root = _make(tmp_path)
    raw = bytearray((root / "manifest.json").read_bytes())
    raw[10:14] = b"\xff\xfe\x00\x81"
    (root / "manifest.json").write_bytes(bytes(raw))
    with pytest.raises(
        ValueError, match="manifest.json' is unreadable or not valid JSON .*manifest is corrupt"
    ):
        open_dataset(root)
    assert main(["data", "info", str(root)]) == 2
    assert "manifest is corrupt" in capsys.readouterr().err


def test_info_of_a_dataset_killed_before_its_first_commit_exits_3(tmp_path, capsys):
    root = _make(tmp_path)
    (root / "COMPLETE").unlink()
    shutil.rmtree(root / "commits")
    assert main(["data", "info", str(root)]) == 3
    shutil.rmtree(root / "arrays.zarr")
    assert main(["data", "info", str(root)]) == 3
    assert "has no data yet" in capsys.readouterr().err
