"""Tiny job configs on the stand-in arm, and the MPC stand-in, for the tests of softkoop.tasks."""

import importlib

import numpy as np


def _have(module, name):
    try:
        return hasattr(importlib.import_module(module), name)
    except ImportError:
        return False


HAVE_EDMD = _have("softkoop.edmd", "EDMD")
HAVE_MPC = _have("softkoop.control", "DenseMPC")
HAVE_DEEP = _have("softkoop.deep", "DeepKoopman")


def toy_config(**over):
    """A pipeline config on the analytic stand-in arm (tests/helpers/standins.py), tiny sizes."""
    models = over.pop(
        "models", [m for m, ok in (("edmd", HAVE_EDMD), ("deep", HAVE_DEEP)) if ok] or ["deep"]
    )
    cfg = {
        "run": {"name": "toy", "threads": 1, "models": models, "tasks": ["tip", "C"]},
        "data": {
            "system": {"kind": "custom", "factory": "helpers.standins:make_toy_arm"},
            "schedule": {"kind": "piecewise", "hold": 0.1},
            "dataset": {"n_train": 12, "n_validation": 2, "n_steps": 80, "chunk_size": 7},
        },
        "deep": {"encoder": [16, 12], "decoder": [12, 16], "epochs": 3},
        "references": {"max_iterations": 8, "settle_s": 0.3, "tip_target": [0.3, 0.2, 0.8]},
        "closed_loop": {"tip_duration_s": 0.3, "shape_duration_s": 0.3},
        "timing": {"steps": [1, 10], "repeats": 1},
        "suite": {
            "duration_s": 0.6,
            "step_s": 0.3,
            "final_window_s": 0.1,
            "scenarios": ["nominal", "input_bias"],
        },
        "figures": {"formats": ["png"]},
    }
    for k, v in over.items():
        cfg[k] = {**cfg.get(k, {}), **v}
    return cfg


def use_stand_in_mpc(monkeypatch):
    """Replace the pipeline's MPC by the least-squares stand-in (tests/helpers/standins.py), so the
    job runs whatever controller is built; returns the stand-ins module."""
    from helpers import standins
    from softkoop.tasks import arm as arm_task

    monkeypatch.setattr(
        arm_task,
        "_make_mpc",
        lambda lm, cfg, w, r=None, bounds=None: standins.CondensedLstsqMPC(
            lm,
            horizon=cfg["mpc"]["horizon"],
            Q=np.diag(w),
            R=(cfg["mpc"]["r"] if r is None else r) * np.eye(lm.n_inputs),
            u_min=np.full(lm.n_inputs, -1.0),
            u_max=np.full(lm.n_inputs, 1.0),
        ),
    )
    return standins
