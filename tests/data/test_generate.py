"""Generation, storage and loading with the stand-in simulator (in-process)."""

from __future__ import annotations

import errno
import json
import os
import shutil

import numpy as np
import pytest
from helpers.data_standin import StandIn, standin_config

from softkoop.config import ConfigError
from softkoop.data import (
    DatasetMismatchError,
    IncompleteDatasetError,
    Schedule,
    generate,
    open_dataset,
)
from softkoop.data import store


def test_contents_equal_direct_simulation(tmp_path):
    cfg = standin_config(n_train=10, n_validation=3, n_steps=40, chunk_size=4, decay=0.8)
    rep = generate(cfg, tmp_path / "ds", progress=False)
    assert (rep.n_trajectories, rep.n_chunks, rep.chunks_generated, rep.chunks_skipped) == (
        13,
        4,
        4,
        0,
    )
    ds = open_dataset(tmp_path / "ds")
    assert (
        ds.complete
        and ds.n_steps == 40
        and ds.sample_dt == 0.01
        and (ds.n_inputs, ds.n_outputs) == (2, 6)
    )
    np.testing.assert_array_equal(ds.t, np.arange(41) * 0.01)
    model, sched = StandIn(decay=0.8), Schedule(kind="piecewise", hold=0.1)
    everything = ds.load("all")
    for i in range(13):
        U = sched.sample(40, 2, 0.01, 7, i)
        np.testing.assert_array_equal(everything.u[i], U)
        np.testing.assert_array_equal(everything.y[i], model.simulate(U))
    train, val = ds.train, ds.validation
    np.testing.assert_array_equal(train.index, np.arange(10))
    np.testing.assert_array_equal(val.index, [10, 11, 12])
    assert (
        train.y.shape == (10, 41, 6) and train.u.shape == (10, 40, 2) and val.y.shape == (3, 41, 6)
    )
    assert ds.verify() == []
    ua = train.aligned_inputs()
    assert ua.shape == (10, 41, 2)
    np.testing.assert_array_equal(ua[:, :40], train.u)
    np.testing.assert_array_equal(ua[:, 40], train.u[:, 39])
    info = ds.info()
    assert info["complete"] and info["n_train"] == 10 and info["root_seed"] == 7
    meta = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert meta["config"]["dataset"]["n_train"] == 10 and meta["softkoop_version"]
    assert meta["model_config"]["decay"] == 0.8 and "SeedSequence" in meta["seeds"]["scheme"]
    rec = json.loads((tmp_path / "ds" / "commits" / "chunk-000003.json").read_text())
    assert (
        (rec["start"], rec["stop"], rec["chunk"]) == (12, 13, 3)
        and rec["cpu_s"] >= 0
        and rec["wall_s"] > 0
    )


def test_chunking_does_not_change_the_data(tmp_path):
    a = generate(standin_config(chunk_size=3), tmp_path / "a", progress=False)
    b = generate(standin_config(chunk_size=13), tmp_path / "b", progress=False)
    assert (a.n_chunks, b.n_chunks) == (5, 1)
    da, db = open_dataset(a.path).load("all"), open_dataset(b.path).load("all")
    np.testing.assert_array_equal(da.y, db.y)
    np.testing.assert_array_equal(da.u, db.u)


def test_iter_batches_and_lazy_arrays(tmp_path):
    generate(
        standin_config(n_train=11, n_validation=2, chunk_size=4), tmp_path / "ds", progress=False
    )
    ds = open_dataset(tmp_path / "ds")
    full = ds.train
    batches = list(ds.iter_batches("train", 3))
    assert [len(b) for b in batches] == [3, 3, 3, 2]
    np.testing.assert_array_equal(np.concatenate([b.y for b in batches]), full.y)
    sh = list(ds.iter_batches("train", 4, shuffle=True, seed=1))
    idx = np.concatenate([b.index for b in sh])
    assert sorted(idx) == list(range(11)) and list(idx) != list(range(11))
    np.testing.assert_array_equal(
        idx, np.concatenate([b.index for b in ds.iter_batches("train", 4, shuffle=True, seed=1)])
    )
    for b in sh:
        np.testing.assert_array_equal(b.y, full.y[b.index])
    np.testing.assert_array_equal(ds.y[2:5], full.y[2:5])  # zarr slicing reads lazily
    np.testing.assert_array_equal(ds.to_dask("u")[:11].compute(), full.u)
    with pytest.raises(
        ValueError, match="split: expected one of 'train', 'validation', 'all', got 'test'"
    ):
        ds.load("test")
    with pytest.raises(ValueError, match="batch_size: must be >= 1"):
        next(ds.iter_batches("train", 0))


def test_record_state(tmp_path):
    generate(
        standin_config(n_train=3, n_validation=0, state_size=4), tmp_path / "x", progress=False
    )
    cfg = standin_config(n_train=3, n_validation=0, state_size=4)
    cfg["dataset"]["record_state"] = True
    generate(cfg, tmp_path / "s", progress=False)
    ds = open_dataset(tmp_path / "s")
    tr = ds.train
    assert ds.has_state and ds.state_fields == ["state"] and tr.state["state"].shape == (3, 41, 4)
    np.testing.assert_array_equal(tr.state["state"], np.concatenate([tr.y, -tr.y], axis=2)[..., :4])
    np.testing.assert_array_equal(ds.to_dask("state/state")[:3].compute(), tr.state["state"])
    assert ds.verify() == []
    assert not open_dataset(tmp_path / "x").has_state


def _snapshot(root):
    return {
        p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted((root / "commits").iterdir())
    }


def test_resume_skips_committed_chunks(tmp_path):
    cfg = standin_config()
    generate(cfg, tmp_path / "ds", progress=False)
    before = _snapshot(tmp_path / "ds")
    rep = generate(cfg, tmp_path / "ds", progress=False)
    assert (rep.chunks_generated, rep.chunks_skipped) == (0, rep.n_chunks)
    assert _snapshot(tmp_path / "ds") == before


def test_mismatched_resume_is_refused_and_changes_nothing(tmp_path):
    generate(standin_config(), tmp_path / "ds", progress=False)
    before = _snapshot(tmp_path / "ds")
    manifest = (tmp_path / "ds" / "manifest.json").read_bytes()
    with pytest.raises(DatasetMismatchError) as e:
        generate(standin_config(n_train=11), tmp_path / "ds", progress=False)
    assert "dataset.n_train: existing 10, requested 11" in str(
        e.value
    ) and "Refusing to mix" in str(e.value)
    with pytest.raises(
        DatasetMismatchError, match="system.overrides.decay: existing <absent>, requested 0.5"
    ):
        generate(standin_config(decay=0.5), tmp_path / "ds", progress=False)
    assert _snapshot(tmp_path / "ds") == before
    assert (tmp_path / "ds" / "manifest.json").read_bytes() == manifest


def test_output_path_that_cannot_be_a_directory_fails_before_work(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OSError, match="cannot write the dataset directory"):
        generate(standin_config(), tmp_path / "file" / "ds", progress=False)
    assert (tmp_path / "file").read_text() == "x"


def test_refuses_foreign_non_empty_directory(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="is not empty and holds no softkoop dataset"):
        generate(standin_config(), tmp_path, progress=False)
    assert sorted(os.listdir(tmp_path)) == ["notes.txt"]


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root ignores permissions")
def test_unwritable_directory_fails_before_work(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(PermissionError, match="cannot write the dataset directory"):
            generate(standin_config(), ro / "ds", progress=False)
        with pytest.raises(PermissionError, match="cannot write the dataset directory"):
            generate(standin_config(), ro, progress=False)
    finally:
        ro.chmod(0o755)
    assert os.listdir(ro) == []


def test_full_disk_is_detected_before_work(tmp_path, monkeypatch):
    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage", lambda p: real(p)._replace(free=1000))
    with pytest.raises(OSError) as e:
        generate(standin_config(), tmp_path / "ds", progress=False)
    assert e.value.errno == errno.ENOSPC and "MB free but the dataset needs" in str(e.value)
    assert not (tmp_path / "ds" / "manifest.json").exists()


def test_write_failure_mid_run_leaves_nothing_marked_complete(tmp_path, monkeypatch):
    """ENOSPC while chunk 2 is being made durable: its data is on disk but never committed."""
    cfg = standin_config(n_train=14, n_validation=2, chunk_size=4)
    ref = generate(cfg, tmp_path / "ref", progress=False)
    real, calls = store.fsync_file, []

    def failing(path):
        calls.append(path)
        if len(calls) == 5:  # 2 arrays per chunk: the 5th fsync is chunk 2's first array
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path)

    monkeypatch.setattr(store, "fsync_file", failing)
    with pytest.raises(OSError, match="No space left"):
        generate(cfg, tmp_path / "ds", progress=False)
    monkeypatch.setattr(store, "fsync_file", real)
    root = tmp_path / "ds"
    assert sorted(p.name for p in (root / "commits").iterdir()) == [
        "chunk-000000.json",
        "chunk-000001.json",
    ]
    assert not (root / "COMPLETE").exists()
    with pytest.raises(IncompleteDatasetError, match="2 of 4 chunks committed"):
        open_dataset(root)
    part = open_dataset(root, allow_partial=True)
    # Chunk 2's rows were written before the failure, yet they are not exposed.
    assert not np.isnan(part.y[8:12]).any()
    np.testing.assert_array_equal(part.indices("train"), np.arange(8))
    assert len(part.indices("validation")) == 0 and not part.complete
    rep = generate(cfg, root, progress=False)
    assert (rep.chunks_skipped, rep.chunks_generated) == (2, 2)
    np.testing.assert_array_equal(
        open_dataset(root).load("all").y, open_dataset(ref.path).load("all").y
    )


def test_verify_detects_corrupted_chunk(tmp_path):
    generate(standin_config(), tmp_path / "ds", progress=False)
    import zarr

    g = zarr.open_group(str(tmp_path / "ds" / "arrays.zarr"), mode="r+")
    g["y"][5, 3, 0] = 123.0
    assert open_dataset(tmp_path / "ds").verify() == [1]


def test_diverging_simulation_is_not_committed(tmp_path):
    with np.errstate(over="ignore", invalid="ignore"):
        with pytest.raises(
            RuntimeError,
            match=r"non-finite outputs for trajectories \[0, 1, 2, 3\]; chunk 0 not committed",
        ):
            generate(standin_config(decay=1e12), tmp_path / "ds", progress=False)
    assert not (tmp_path / "ds" / "commits").exists() or not list(
        (tmp_path / "ds" / "commits").iterdir()
    )


def test_config_errors_name_the_key(tmp_path):
    cfg = standin_config()
    cfg["dataset"]["n_trian"] = 3
    with pytest.raises(
        ConfigError, match=r"'dataset.n_trian' is unknown \(value 3\) \(did you mean 'n_train'\?\)"
    ):
        generate(cfg, tmp_path / "ds", progress=False)
    cfg = standin_config()
    del cfg["dataset"]["n_steps"]
    cfg["dataset"]["duration"] = 0.105
    with pytest.raises(
        ConfigError,
        match=r"'dataset.duration': value 0.105 is not allowed; it must be a positive multiple",
    ):
        generate(cfg, tmp_path / "ds", progress=False)
    cfg = standin_config()
    cfg["system"]["factory"] = "no_such_module_xyz:make"
    with pytest.raises(ConfigError, match="cannot import module 'no_such_module_xyz'"):
        generate(cfg, tmp_path / "ds", progress=False)
    assert not (tmp_path / "ds").exists()


def test_open_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="is not a softkoop dataset"):
        open_dataset(tmp_path)


def test_killed_right_after_the_manifest_resumes(tmp_path):
    cfg = standin_config()
    ref = open_dataset(generate(cfg, tmp_path / "ref", progress=False).path).load("all")
    root = tmp_path / "ds"
    generate(cfg, root, progress=False)
    for name in ("arrays.zarr", "commits"):
        shutil.rmtree(root / name)
    (root / "COMPLETE").unlink()
    with pytest.raises(IncompleteDatasetError, match="has no data yet"):
        open_dataset(root)
    assert generate(cfg, root, progress=False).chunks_generated == 4
    np.testing.assert_array_equal(open_dataset(root).load("all").y, ref.y)


def test_bad_threads(tmp_path):
    with pytest.raises(ValueError, match="threads: must be >= 1"):
        generate(standin_config(), tmp_path / "ds", threads=0, progress=False)
