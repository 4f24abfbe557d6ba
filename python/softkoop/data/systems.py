"""Build the simulated system named by a ``[system]`` table and run it on a batch of inputs.

The rod kinds map to :mod:`softkoop.rod` (``soft_arm``, ``grid``, ``cantilever``) and run on its
batch C++ simulator (``simulate_batch``, threads, GIL released). ``kind = "custom"`` imports a
user factory ``"module:callable"``; the object it returns must provide

* ``n_inputs``, ``n_outputs`` (ints), ``sample_dt`` (float, s) and ``config`` (a JSON-able dict);
* ``simulate_batch(U, threads=None, record_state=False)`` with ``U`` of shape (B, T, m) returning
  an object (or dict) with ``y`` of shape (B, T + 1, p) and, if ``record_state``, ``state`` of
  shape (B, T + 1, ...).

The same protocol is what generation code relies on, so a model needs nothing else.
"""

from __future__ import annotations

import functools
import importlib
import json
from typing import Any

import numpy as np

from softkoop.config import ConfigError, canonical_json

__all__ = ["build_model", "simulate_batch", "import_callable", "model_config"]


def import_callable(spec: str):
    """Import ``"package.module:attribute"`` and return the attribute (must be callable)."""
    if not isinstance(spec, str) or spec.count(":") != 1:
        raise ConfigError(f"factory {spec!r}: expected 'module:callable'")
    mod_name, attr = spec.split(":")
    try:
        module = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(f"factory {spec!r}: cannot import module {mod_name!r} ({exc})") from None
    fn = getattr(module, attr, None)
    if not callable(fn):
        raise ConfigError(f"factory {spec!r}: module {mod_name!r} has no callable {attr!r}")
    return fn


def _build(system: dict):
    kind = system["kind"]
    overrides = dict(system["overrides"])
    if kind == "custom":
        factory = import_callable(system["factory"])
        try:
            return factory(**overrides)
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"config key 'system.overrides' ({system['factory']}): {exc}"
            ) from None
    import softkoop.rod as rod

    try:
        if kind == "arm":
            return rod.soft_arm(**overrides)
        if kind == "cantilever":
            return rod.cantilever(**overrides)
        return rod.grid(system["grid_size"], **overrides)
    except (TypeError, ValueError) as exc:  # unknown or invalid override: the rod names it
        raise ConfigError(
            f"config key 'system.overrides' (system.kind = {kind!r}): {exc}"
        ) from None


@functools.lru_cache(maxsize=4)
def _build_cached(system_json: str):
    return _build(json.loads(system_json))


def build_model(system: dict):
    """The model for a resolved ``[system]`` table (cached per process: Dask workers reuse it)."""
    model = _build_cached(canonical_json(system))
    for attr in ("n_inputs", "n_outputs", "sample_dt"):
        if not hasattr(model, attr):
            raise ConfigError(f"system {system['kind']!r}: the model has no {attr!r} attribute")
    return model


def model_config(model) -> dict:
    """The model's JSON-able configuration (``model.config``), or ``{}`` if it has none."""
    cfg = getattr(model, "config", {})
    cfg = cfg() if callable(cfg) else cfg
    return json.loads(json.dumps(cfg, default=_json_default))


def _json_default(obj: Any):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


def _field(result, name: str):
    return result[name] if isinstance(result, dict) else getattr(result, name)


# Full-state records of the rod simulator, stored under these names.
ROD_STATE_FIELDS = ("positions", "velocities", "directors")


def simulate_batch(
    model,
    kind: str,
    U: np.ndarray,
    *,
    threads: int | None = None,
    record_state: bool = False,
    on_done=None,
) -> dict:
    """Simulate every input sequence of ``U`` (B, T, m).

    Returns ``{"y": (B, T+1, p)}`` plus, with ``record_state``, ``"state"``: a dict of named
    arrays (B, T+1, ...): for rods ``positions`` (nodes, 3), ``velocities`` (nodes, 3) and
    ``directors`` (elements, 3, 3) in the rod's per-rod layout; for custom systems whatever
    they return (one array is stored as ``state``). ``on_done(k)`` is told of every k newly
    finished trajectories; for rods it runs from the simulator's progress callback, which also
    lets Ctrl-C interrupt a long batch.
    """
    if kind == "custom":
        result = model.simulate_batch(U, threads=threads, record_state=record_state)
        if on_done is not None:
            on_done(U.shape[0])
        state = _field(result, "state") if record_state else None
        if state is not None and not isinstance(state, dict):
            state = {"state": state}
    else:
        import softkoop.rod as rod

        record = ("tracking", *ROD_STATE_FIELDS) if record_state else ("tracking",)
        progress = False
        if on_done is not None:
            seen = [0]

            def progress(done, _total):  # cumulative count -> increments
                if done > seen[0]:
                    on_done(done - seen[0])
                    seen[0] = done

        result = rod.simulate_batch(model, U, threads=threads, progress=progress, record=record)
        state = {name: _field(result, name) for name in ROD_STATE_FIELDS} if record_state else None
    out: dict = {"y": np.ascontiguousarray(_field(result, "y"), dtype=np.float64)}
    if record_state:
        out["state"] = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in state.items()}
    B, T, _ = U.shape
    if out["y"].shape[:2] != (B, T + 1):
        raise RuntimeError(
            f"simulator returned y of shape {out['y'].shape}, expected ({B}, {T + 1}, p)"
        )
    return out
