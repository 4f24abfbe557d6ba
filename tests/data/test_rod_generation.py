"""Generation on the real batch C++ rod simulator (small sizes)."""

from __future__ import annotations

import numpy as np
import pytest

from softkoop.config import ConfigError
from softkoop.data import Schedule, generate, open_dataset

rod = pytest.importorskip("softkoop.rod")


def test_arm_dataset_equals_direct_batch_simulation(tmp_path):
    cfg = {
        "preset": "thesis-deep",
        "dataset": {"n_train": 3, "n_validation": 2, "n_steps": 20, "chunk_size": 2},
    }
    rep = generate(cfg, tmp_path / "arm", threads=2, progress=False)
    ds = open_dataset(rep.path)
    assert (ds.n_inputs, ds.n_outputs, ds.sample_dt, ds.n_steps) == (10, 18, 0.01, 20)
    U = Schedule(kind="piecewise", hold=0.5).sample_batch(20, 10, 0.01, 0, range(5))
    ref = rod.simulate_batch(rod.soft_arm(), U, threads=1, progress=False)
    allt = ds.load("all")
    np.testing.assert_array_equal(allt.u, U)
    np.testing.assert_array_equal(allt.y, ref.y)  # identical for any thread count / chunking
    assert (
        ds.manifest["model_config"]["n_elements"] == 20
        and ds.manifest["model_config"]["kind"] == "arm"
    )


def test_grid_and_state_records(tmp_path):
    cfg = {
        "system": {"kind": "grid", "grid_size": 1, "overrides": {"n_elements": 4}},
        "schedule": {"kind": "smooth", "hold": 0.05},
        "dataset": {"n_train": 2, "n_steps": 3, "chunk_size": 2, "record_state": True},
    }
    ds = open_dataset(generate(cfg, tmp_path / "grid", progress=False).path)
    model = rod.grid(1, n_elements=4)
    tr = ds.train
    assert tr.y.shape == (2, 4, model.n_outputs) and tr.u.shape == (2, 3, model.n_inputs)
    assert ds.state_fields == ["directors", "positions", "velocities"]
    assert tr.state["positions"].shape == (2, 4, model.n_rods, 5, 3)
    assert tr.state["directors"].shape == (2, 4, model.n_rods, 4, 3, 3)
    ref = model.simulate(tr.u[1], record=("tracking", "positions"))
    np.testing.assert_array_equal(tr.state["positions"][1], ref.positions)
    np.testing.assert_array_equal(tr.y[1], ref.y)


def test_rod_config_errors_name_the_key(tmp_path):
    with pytest.raises(
        ConfigError,
        match=r"'system.overrides' \(system.kind = 'arm'\): soft_arm: unknown parameter\(s\) \['n_elem'\]",
    ):
        generate(
            {"system": {"overrides": {"n_elem": 5}}, "dataset": {"n_train": 1, "n_steps": 2}},
            tmp_path / "a",
            progress=False,
        )
    with pytest.raises(
        ConfigError, match=r"'system.overrides': dt = 0.01 s exceeds the stability estimate"
    ):
        generate(
            {"system": {"overrides": {"dt": 0.01}}, "dataset": {"n_train": 1, "n_steps": 2}},
            tmp_path / "b",
            progress=False,
        )
    with pytest.raises(
        ConfigError, match="has no inputs, so all 3 trajectories would be identical"
    ):
        generate(
            {"system": {"kind": "cantilever"}, "dataset": {"n_train": 3, "n_steps": 2}},
            tmp_path / "c",
            progress=False,
        )
    with pytest.raises(
        ConfigError,
        match="'dataset.duration': value 0.015 is not allowed; it must be a positive multiple",
    ):
        generate({"dataset": {"n_train": 1, "duration": 0.015}}, tmp_path / "d", progress=False)
    assert not any((tmp_path / x).exists() for x in "abcd")


def test_cantilever_without_inputs(tmp_path):
    cfg = {
        "system": {"kind": "cantilever", "overrides": {"n_elements": 4}},
        "dataset": {"n_train": 1, "n_steps": 4, "chunk_size": 1},
    }
    ds = open_dataset(generate(cfg, tmp_path / "c", progress=False).path)
    tr = ds.train
    assert tr.u.shape == (1, 4, 0) and tr.y.shape == (1, 5, 18)
    ref = rod.cantilever(n_elements=4).simulate(np.zeros((4, 0)))
    np.testing.assert_array_equal(tr.y[0], ref.y)
    assert tr.y[0, -1, -1] < 0  # the tip sags under gravity (-z)


@pytest.mark.parametrize(
    "name, shape",
    [
        ("edmd", (36, 2000, 10, 18)),
        ("deep", (1000, 300, 10, 18)),
        ("grid", (60, 300, 12, 216)),
        ("cantilever", (1, 2000, 0, 18)),
    ],
)
def test_shipped_configs_plan_on_the_rod_models(name, shape):
    from pathlib import Path

    from softkoop.data import plan_dataset

    p = plan_dataset(Path(__file__).resolve().parents[2] / "configs" / f"data_{name}.toml")
    assert (p.n_trajectories, p.n_steps, p.n_inputs, p.n_outputs) == shape
