"""The grid job's config (softkoop.tasks.config.GRID_SCHEMA): strict keys and cross-checks."""

import pytest

from softkoop.config import ConfigError


def _raw(**over):
    raw = {
        "run": {"job": "grid"},
        "data": {
            "system": {"kind": "grid", "grid_size": 2},
            "dataset": {"n_train": 2, "n_steps": 10},
        },
    }
    for k, v in over.items():
        raw[k] = {**raw.get(k, {}), **v}
    return raw


def test_grid_config_is_strict():
    from softkoop import tasks

    cfg = tasks.resolve_config(_raw())
    assert cfg["control"]["weighting"] == "metric" and cfg["references"]["input_bound"] == 0.8
    with pytest.raises(ConfigError, match="references.good_enough"):
        tasks.resolve_config(_raw(references={"good_enough": 0.1}))
    with pytest.raises(ConfigError, match="input_bound"):
        tasks.resolve_config(_raw(references={"input_bound": 1.5}))
    with pytest.raises(ConfigError, match="run.shapes"):
        tasks.resolve_config(_raw(run={"shapes": ["saddle"]}))
    with pytest.raises(ConfigError, match="weighting"):
        tasks.resolve_config(_raw(control={"weighting": "uniform"}))
    with pytest.raises(ConfigError, match="data.system.kind"):
        tasks.resolve_config(
            _raw(data={"system": {"kind": "arm"}, "dataset": {"n_train": 2, "n_steps": 10}})
        )
