"""Strict TOML config validation (softkoop.config) and the dataset schema / presets."""

from __future__ import annotations

from pathlib import Path

import pytest

from softkoop.config import ConfigError, Field, config_hash, load_toml, merge, resolve
from softkoop.data import PRESETS, resolve_dataset_config

REPO = Path(__file__).resolve().parents[2]

SCHEMA = {
    "name": Field(str, "x", choices=("x", "y")),
    "solver": {
        "tol": Field(float, 1e-6, minimum=0.0, exclusive_minimum=True),
        "iters": Field(int, 10, minimum=1),
        "verbose": Field(bool, False),
    },
    "need": Field(int, doc="a required integer"),
    "weights": Field(list, [], item_type=float, minimum=0.0),
}


def test_resolve_fills_defaults_and_converts_ints_to_float():
    cfg = resolve({"need": 3, "solver": {"tol": 1}}, SCHEMA)
    assert cfg == {
        "name": "x",
        "solver": {"tol": 1.0, "iters": 10, "verbose": False},
        "need": 3,
        "weights": [],
    }
    assert isinstance(cfg["solver"]["tol"], float)


def test_unknown_key_names_key_value_allowed_and_hint():
    with pytest.raises(ConfigError) as e:
        resolve({"need": 1, "solver": {"iter": 5}}, SCHEMA)
    msg = str(e.value)
    assert "'solver.iter'" in msg and "value 5" in msg and "did you mean 'iters'" in msg
    assert "iters, tol, verbose" in msg


@pytest.mark.parametrize(
    "raw, words",
    [
        ({"need": 1, "name": "z"}, ["'name'", "'z'", "allowed: 'x', 'y'"]),
        ({"need": 1.5}, ["'need'", "1.5", "integer"]),
        ({"need": True}, ["'need'", "True", "integer"]),
        ({"need": 1, "solver": {"tol": 0.0}}, ["'solver.tol'", "0.0", "> 0.0"]),
        ({"need": 1, "solver": {"iters": 0}}, ["'solver.iters'", ">= 1"]),
        ({"need": 1, "solver": {"verbose": 1}}, ["'solver.verbose'", "boolean"]),
        ({"need": 1, "solver": 3}, ["'solver'", "table"]),
        ({"need": 1, "weights": [1.0, -2]}, ["'weights'", "item 1", ">= 0.0"]),
        ({}, ["'need'", "required", "a required integer"]),
    ],
)
def test_bad_values_are_named(raw, words):
    with pytest.raises(ConfigError) as e:
        resolve(raw, SCHEMA)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_config_error_is_value_error_and_hash_ignores_key_order():
    assert issubclass(ConfigError, ValueError)
    assert config_hash({"a": 1, "b": {"c": 2, "d": 3}}) == config_hash(
        {"b": {"d": 3, "c": 2}, "a": 1}
    )
    assert config_hash({"a": 1}) != config_hash({"a": 1.5})


def test_load_toml_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_toml(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[dataset\nn_train = 3\n")
    with pytest.raises(ConfigError, match="bad.toml: invalid TOML"):
        load_toml(bad)


def test_dataset_config_rules():
    with pytest.raises(ConfigError, match="'dataset.n_train' is required"):
        resolve_dataset_config({"dataset": {"n_steps": 10}})
    with pytest.raises(ConfigError, match="give exactly one"):
        resolve_dataset_config({"dataset": {"n_train": 2, "n_steps": 10, "duration": 1.0}})
    with pytest.raises(ConfigError, match="give exactly one"):
        resolve_dataset_config({"dataset": {"n_train": 2}})
    with pytest.raises(ConfigError, match="'system.factory' is required"):
        resolve_dataset_config(
            {"system": {"kind": "custom"}, "dataset": {"n_train": 2, "n_steps": 3}}
        )
    with pytest.raises(ConfigError, match="only allowed with system.kind = 'custom'"):
        resolve_dataset_config(
            {"system": {"factory": "a:b"}, "dataset": {"n_train": 2, "n_steps": 3}}
        )
    with pytest.raises(
        ConfigError, match=r"'schedule.kind': value 'ramp' is not allowed; allowed: 'step'"
    ):
        resolve_dataset_config(
            {"schedule": {"kind": "ramp"}, "dataset": {"n_train": 2, "n_steps": 3}}
        )
    with pytest.raises(
        ConfigError, match=r"'schedule.amplitude': value 1.5 is not allowed; must be <= 1.0"
    ):
        resolve_dataset_config(
            {"schedule": {"amplitude": 1.5}, "dataset": {"n_train": 2, "n_steps": 3}}
        )
    with pytest.raises(
        ConfigError, match="'preset': value 'thesis' is not allowed; allowed: 'thesis-edmd'"
    ):
        resolve_dataset_config({"preset": "thesis"})


def test_presets_match_the_thesis_and_allow_overrides():
    edmd = resolve_dataset_config({"preset": "thesis-edmd"})["dataset"]
    assert (edmd["n_train"], edmd["n_validation"], edmd["duration"]) == (30, 6, 20.0)
    deep = resolve_dataset_config({"preset": "thesis-deep"})["dataset"]
    assert (deep["n_train"] + deep["n_validation"], deep["n_steps"]) == (1000, 300)
    assert deep["n_validation"] / 1000 == 0.2
    # A user n_steps replaces the preset's duration instead of colliding with it.
    short = resolve_dataset_config({"preset": "thesis-edmd", "dataset": {"n_steps": 50}})["dataset"]
    assert short["n_steps"] == 50 and short["duration"] is None and short["n_train"] == 30


SHIPPED = {
    "data_edmd.toml": "thesis-edmd",
    "data_deep.toml": "thesis-deep",
    "data_grid.toml": "thesis-grid",
    "data_cantilever.toml": "cantilever",
}


@pytest.mark.parametrize("name, preset", sorted(SHIPPED.items()))
def test_shipped_configs_spell_out_their_preset(name, preset):
    cfg = resolve_dataset_config(REPO / "configs" / name)
    assert cfg == resolve_dataset_config(PRESETS[preset])


# Configs that are a preset with documented changes: name -> (preset, the changes).
VARIANTS = {
    "data_deep_accuracy.toml": (
        "thesis-deep",
        {"system": {"overrides": {"torque_scale": 40.0}}, "schedule": {"amplitude": 0.3}},
    )
}


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_shipped_variant_configs_are_their_preset_with_only_the_documented_changes(name):
    preset, changes = VARIANTS[name]
    cfg = resolve_dataset_config(REPO / "configs" / name)
    assert cfg == resolve_dataset_config(merge(PRESETS[preset], changes))
    assert cfg != resolve_dataset_config(PRESETS[preset])


def test_every_shipped_data_config_is_checked():
    assert sorted(p.name for p in (REPO / "configs").glob("data_*.toml")) == sorted(
        {**SHIPPED, **VARIANTS}
    )
