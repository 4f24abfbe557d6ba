"""Dataset configuration: the schema of a ``softkoop data generate`` TOML file and thesis presets.

A config has three tables (every key is optional unless marked, see :data:`DATASET_SCHEMA` or
``docs/datasets.md``)::

    preset = "thesis-edmd"      # optional: start from a preset, the keys below override it

    [system]                    # which robot
    kind = "arm"                # arm | grid | cantilever | custom
    grid_size = 2               # cells per side (grid only)
    factory = "pkg.mod:make"    # kind = "custom": callable(**overrides) -> model
    [system.overrides]          # keyword overrides of the rod factory, e.g. n_elements = 20

    [schedule]                  # input schedule, see softkoop.data.schedules
    kind = "step"               # step | piecewise | smooth | chirp
    amplitude = 1.0             # inputs in [-amplitude, amplitude]^m
    hold = 0.5                  # s, piecewise / smooth
    f0 = 0.1                    # Hz, chirp
    f1 = 2.0

    [dataset]
    n_train = 30                # required (or from the preset)
    n_validation = 6            # split by trajectory: indices >= n_train are validation
    duration = 20.0             # s per trajectory, or give n_steps instead (exactly one)
    seed = 0                    # root seed; trajectory i uses SeedSequence([seed, i])
    chunk_size = 6              # trajectories per storage chunk (the unit of commit/resume)
    record_state = false        # also store the full simulator state
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from softkoop.config import REQUIRED, ConfigError, Field, load_toml, merge, resolve

from .schedules import SCHEDULE_KINDS

__all__ = [
    "DATASET_SCHEMA",
    "PRESETS",
    "SYSTEM_KINDS",
    "resolve_dataset_config",
    "load_dataset_config",
]

SYSTEM_KINDS = ("arm", "grid", "cantilever", "custom")

DATASET_SCHEMA: dict = {
    "preset": Field(str, None, doc="name of a preset in softkoop.data.PRESETS to start from"),
    "system": {
        "kind": Field(
            str, "arm", choices=SYSTEM_KINDS, doc="robot: softkoop.rod.soft_arm / grid / cantilever"
        ),
        "grid_size": Field(int, 2, minimum=1, doc="cells per side of the grid (kind = 'grid')"),
        "factory": Field(str, None, doc="'module:callable' returning a model (kind = 'custom')"),
        "overrides": Field(dict, {}, doc="keyword overrides passed to the rod factory"),
    },
    "schedule": {
        "kind": Field(str, "step", choices=SCHEDULE_KINDS, doc="input schedule family"),
        "amplitude": Field(
            float,
            1.0,
            minimum=0.0,
            maximum=1.0,
            exclusive_minimum=True,
            doc="inputs lie in [-amplitude, amplitude]^m",
        ),
        "hold": Field(
            float, 0.5, minimum=0.0, exclusive_minimum=True, doc="s between random levels/knots"
        ),
        "f0": Field(float, 0.1, minimum=0.0, doc="chirp start frequency, Hz"),
        "f1": Field(float, 2.0, minimum=0.0, doc="chirp end frequency, Hz"),
    },
    "dataset": {
        "n_train": Field(int, REQUIRED, minimum=1, doc="training trajectories"),
        "n_validation": Field(
            int, 0, minimum=0, doc="validation trajectories (indices after the training ones)"
        ),
        "duration": Field(
            float,
            None,
            minimum=0.0,
            exclusive_minimum=True,
            doc="s per trajectory (a multiple of the sample time); or n_steps",
        ),
        "n_steps": Field(
            int, None, minimum=1, doc="input samples per trajectory (outputs: n_steps + 1)"
        ),
        "seed": Field(int, 0, minimum=0, doc="root seed"),
        "chunk_size": Field(
            int, 32, minimum=1, doc="trajectories per chunk (unit of commit and resume)"
        ),
        "record_state": Field(bool, False, doc="also store the full simulator state"),
    },
}

# Thesis presets (thesis ch. 2.2 and 3): Ts = 0.01 s comes from the rod model.
PRESETS: dict[str, dict] = {
    # EDMD identification set: 30 training + 6 validation step-input trajectories of 20 s
    # (2000 inputs, 2001 output samples each); the arm settles to a steady shape.
    "thesis-edmd": {
        "system": {"kind": "arm"},
        "schedule": {"kind": "step", "amplitude": 1.0},
        "dataset": {"n_train": 30, "n_validation": 6, "duration": 20.0, "seed": 0, "chunk_size": 6},
    },
    # Deep Koopman set: 1000 random-input trajectories of 300 steps, split 80/20 by trajectory.
    "thesis-deep": {
        "system": {"kind": "arm"},
        "schedule": {"kind": "piecewise", "amplitude": 1.0, "hold": 0.5},
        "dataset": {
            "n_train": 800,
            "n_validation": 200,
            "n_steps": 300,
            "seed": 0,
            "chunk_size": 50,
        },
    },
    # 2x2 grid: 30 identification + 30 validation trajectories of 300 steps with random inputs.
    "thesis-grid": {
        "system": {"kind": "grid", "grid_size": 2},
        "schedule": {"kind": "piecewise", "amplitude": 1.0, "hold": 0.5},
        "dataset": {"n_train": 30, "n_validation": 30, "n_steps": 300, "seed": 0, "chunk_size": 10},
    },
    # Steel cantilever (thesis ch. 2 validation case): released from rest under gravity, 2 s sampled
    # every 1e-3 s. It has no inputs, so a single trajectory (5 M internal steps of 4e-7 s).
    "cantilever": {
        "system": {"kind": "cantilever"},
        "schedule": {"kind": "step"},
        "dataset": {"n_train": 1, "n_validation": 0, "duration": 2.0, "seed": 0, "chunk_size": 1},
    },
}


def resolve_dataset_config(raw: Mapping[str, Any] | str | Path) -> dict:
    """Validate a dataset config (a mapping, or a path to a TOML file) and fill in defaults.

    A ``preset`` key starts from :data:`PRESETS` ``[preset]``; the other keys override it.

    Raises
    ------
    ConfigError
        Unknown key, bad value or inconsistent combination; the message names the key, the value
        and what is allowed.
    """
    if isinstance(raw, (str, Path)):
        raw = load_toml(raw)
    if not isinstance(raw, Mapping):
        raise ConfigError(
            f"config: expected a table (dict) or a TOML path, got {type(raw).__name__}"
        )
    preset = raw.get("preset")
    if preset is not None:
        if preset not in PRESETS:
            raise ConfigError(
                f"config key 'preset': value {preset!r} is not allowed; allowed: {', '.join(map(repr, PRESETS))}"
            )
        base = merge(PRESETS[preset], {})
        # The trajectory length is given once: a user's n_steps replaces a preset's duration
        # (and vice versa) instead of colliding with it.
        user_ds = raw.get("dataset", {})
        if isinstance(user_ds, Mapping):
            for key, other in (("duration", "n_steps"), ("n_steps", "duration")):
                if key in user_ds:
                    base["dataset"].pop(other, None)
        raw = merge(base, raw)
    cfg = resolve(raw, DATASET_SCHEMA)
    system, ds = cfg["system"], cfg["dataset"]
    if system["kind"] == "custom" and not system["factory"]:
        raise ConfigError(
            "config key 'system.factory' is required when system.kind = 'custom' ('module:callable')"
        )
    if system["kind"] != "custom" and system["factory"]:
        raise ConfigError(
            f"config key 'system.factory': value {system['factory']!r} is only allowed with system.kind = 'custom' "
            f"(got kind {system['kind']!r})"
        )
    if (ds["duration"] is None) == (ds["n_steps"] is None):
        raise ConfigError(
            "config keys 'dataset.duration' and 'dataset.n_steps': give exactly one "
            f"(got duration={ds['duration']!r}, n_steps={ds['n_steps']!r})"
        )
    return cfg


def load_dataset_config(path: str | Path, *, seed: int | None = None) -> dict:
    """Load and resolve a dataset TOML file, optionally overriding ``dataset.seed``."""
    raw = load_toml(path)
    if seed is not None:
        raw = merge(raw, {"dataset": {"seed": seed}})
    return resolve_dataset_config(raw)
