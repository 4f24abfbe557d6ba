"""Identification datasets: input schedules, generation (local or Dask), crash-safe storage, loading.

Typical use::

    from softkoop import data
    report = data.generate("configs/data_edmd.toml", "runs/edmd-data")
    ds = data.open_dataset("runs/edmd-data")
    train = ds.train              # Trajectories(index, t, y (B, T+1, p), u (B, T, m))
    for batch in ds.iter_batches("train", 64, shuffle=True, seed=0): ...

See docs/datasets.md for the config keys and the on-disk format.
"""

from .config import (
    DATASET_SCHEMA,
    PRESETS,
    SYSTEM_KINDS,
    load_dataset_config,
    resolve_dataset_config,
)
from .dataset import Dataset, Trajectories, open_dataset
from .generate import DatasetPlan, GenerationReport, generate, plan_dataset
from .schedules import (
    SCHEDULE_KINDS,
    Schedule,
    chirp,
    piecewise_constant,
    smoothed_random,
    step_input,
    trajectory_rng,
)
from .store import CorruptChunkError, DatasetMismatchError, IncompleteDatasetError

__all__ = [
    "DATASET_SCHEMA",
    "PRESETS",
    "SYSTEM_KINDS",
    "load_dataset_config",
    "resolve_dataset_config",
    "Dataset",
    "Trajectories",
    "open_dataset",
    "DatasetPlan",
    "GenerationReport",
    "generate",
    "plan_dataset",
    "SCHEDULE_KINDS",
    "Schedule",
    "chirp",
    "piecewise_constant",
    "smoothed_random",
    "step_input",
    "trajectory_rng",
    "CorruptChunkError",
    "DatasetMismatchError",
    "IncompleteDatasetError",
]
