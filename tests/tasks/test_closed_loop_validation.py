"""softkoop.tasks.closed_loop_validation: the controlled model on closed-loop data beside the
open-loop job set, and the physics floor."""

import types

import numpy as np

import softkoop.rod as rod
from softkoop.edmd import EDMD
from softkoop.tasks.closed_loop_validation import closed_loop_validation_stage, physics_floor
from softkoop.tasks.common import Stages


def _arm_and_model(n=6, T=60):
    arm = rod.soft_arm(torque_scale=80.0, muscle_profile="material")
    rng = np.random.default_rng(3)
    U = np.repeat(rng.uniform(-0.2, 0.2, (n, T // 20, arm.n_inputs)), 20, axis=1)
    Y = np.asarray(rod.simulate_batch(arm, U, threads=2, progress=False).y)
    lm = EDMD(delays=1).fit(list(Y), [np.vstack([u, u[-1:]]) for u in U]).model_
    return arm, Y, U, lm


def test_floor_is_small_on_the_memoryless_profile_and_the_stage_fills_metrics(tmp_path):
    arm, Y, U, lm = _arm_and_model()
    floor = physics_floor(arm, Y[:2], U[:2], 1.0, 0, 2)
    assert floor.shape == (2, Y.shape[1]) and np.all(np.isfinite(floor))
    assert floor.max() < 1e-6  # the material profile: a smooth function of u

    saved = []
    ctx = types.SimpleNamespace(
        cfg={
            "suite": {"validation_runs": 2, "validation_steps": 30, "model": "edmd"},
            "run": {"seed": 0},
        },
        metrics={"suite": {"lines": []}},
        st=Stages(False),
        threads=2,
        save=lambda fig, name: saved.append(name),
    )
    val = types.SimpleNamespace(y=Y[:2], u=U[:2])
    entry = closed_loop_validation_stage(ctx, arm, val, {"edmd": lm}, 1.0)
    assert saved == ["validation_closed_loop"]
    assert ctx.metrics["suite"]["validation"] is entry
    for key in ("open_loop_job_set", "closed_loop_set"):
        e = entry[key]
        assert e["n_trajectories"] == 2
        assert e["mean_error_max"] >= e["mean_error_min"] > 0
        assert e["floor_mean_error_max"] < e["mean_error_max"]
    assert entry["closed_loop_data"]["noise"] == 0.02
