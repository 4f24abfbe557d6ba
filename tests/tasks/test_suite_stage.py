"""softkoop.tasks.suite_stage: the headline controller chosen by ``suite.controller``, its
config checks, and the validation of the model it controls with."""

import types

import numpy as np
import pytest
from helpers.standins import make_toy_arm
from helpers.toy_jobs import toy_config

import softkoop.rod as rod
from softkoop import tasks
from softkoop.config import ConfigError
from softkoop.edmd import EDMD
from softkoop.kinematic_model import KinematicEDMD, KinematicModel
from softkoop.kinematic_offset_free import KinematicOffsetFreeMPC
from softkoop.offset_free import OffsetFreeMPC
from softkoop.tasks.closed_loop_validation import closed_loop_validation_stage
from softkoop.tasks.common import Stages, validation_errors
from softkoop.tasks.suite_stage import HEADLINE_CONTROLLERS, headline_controller


def test_default_headline_controller_is_the_direct_path_option():
    cfg = tasks.load_config()
    assert cfg["suite"]["controller"] == "kinematic_path_qramp_direct_metres_target_integral"
    assert cfg["suite"]["processes"] == 2
    assert cfg["references"]["tip_selection"] == "holdable"  # the suite's tip reference
    for name in (
        "kinematic_path_qramp_direct_noise",
        "kinematic_path_qramp_direct_step",
        "kinematic_path_qramp_direct_antiwindup",
        "kinematic_path_qramp_direct_target_integral",
        "kinematic_path_qramp_direct_metres_target_integral",
    ):
        assert name in HEADLINE_CONTROLLERS
    assert "kinematic_path_prior" not in HEADLINE_CONTROLLERS
    for name in HEADLINE_CONTROLLERS:
        cfg = tasks.resolve_config(toy_config(models=["edmd"], suite={"controller": name}))
        assert cfg["suite"]["controller"] == name


@pytest.mark.parametrize(
    "name,fragment",
    [
        ("local_data", "plant knowledge"),
        ("local_data_input", "plant knowledge"),
        ("online_rls", "unknown controller"),
        ("kinematc_guarded", "unknown controller"),
        ("kinematic_path_prior", "worker process"),
    ],
)
def test_plant_knowledge_or_unknown_controller_is_a_config_error(name, fragment):
    with pytest.raises(ConfigError, match=r"suite\.controller.*" + fragment):
        tasks.resolve_config(toy_config(models=["edmd"], suite={"controller": name}))


def test_suite_processes_and_tip_selection_are_checked():
    with pytest.raises(ConfigError, match=r"suite\.processes"):
        tasks.resolve_config(toy_config(models=["edmd"], suite={"processes": 0}))
    with pytest.raises(ConfigError, match=r"references\.tip_selection"):
        tasks.resolve_config(toy_config(models=["edmd"], references={"tip_selection": "best"}))


def _toy_data(n=12, T=80, seed=1):
    plant = make_toy_arm()
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(-0.5, 0.5, (n, T // 10, plant.n_inputs)), 10, axis=1)
    Y = plant.simulate_batch(U)["y"]
    return plant, list(Y), [np.vstack([u, u[-1:]]) for u in U]


def test_headline_controller_builds_the_configured_option_on_the_job_model():
    plant, Ys, Us = _toy_data()
    cfg = tasks.resolve_config(toy_config(models=["edmd"], suite={"controller": "model_only"}))
    lm = EDMD(**cfg["edmd"]).fit(Ys, Us).model_
    ref = Ys[0][-1]
    ctrl = headline_controller(cfg, plant, lm, (Ys, Us), ref)
    assert isinstance(ctrl, OffsetFreeMPC) and ctrl.model is lm

    cfg["suite"]["controller"] = "kinematic_guarded"
    cfg["edmd"] = {"delays": 2, "degree": 1}
    ctrl = headline_controller(cfg, plant, lm, (Ys, Us), ref)
    assert isinstance(ctrl, KinematicOffsetFreeMPC)
    assert isinstance(ctrl.model, KinematicModel)
    assert ctrl.model.n_delays == 2  # the [edmd] delays, not KinematicEDMD's default


def test_validation_errors_of_a_kinematic_model_match_its_own_rollouts():
    plant, Ys, Us = _toy_data()
    cfg = tasks.resolve_config(toy_config(models=["edmd"]))
    km = headline_controller(cfg, plant, None, (Ys, Us), Ys[0][-1]).model
    Y = np.stack(Ys)
    U = np.stack([u[:-1] for u in Us])
    ve = validation_errors(km, Y, U)
    d = km.n_delays
    for i in range(2):
        ref = km.predict(Y[i, : d + 1], U[i, :d], U[i, d:])
        np.testing.assert_allclose(ve["prediction"][i], ref, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(ve["mean_error"])) and ve["mean_error"].max() > 0
    with pytest.raises(TypeError, match="lm: .*model protocol"):
        validation_errors(object(), Y, U)


def test_the_validation_stage_scores_the_controllers_model(tmp_path):
    arm = rod.soft_arm(torque_scale=80.0, muscle_profile="material")
    rng = np.random.default_rng(3)
    U = np.repeat(rng.uniform(-0.2, 0.2, (6, 3, arm.n_inputs)), 20, axis=1)
    Y = np.asarray(rod.simulate_batch(arm, U, threads=2, progress=False).y)
    data = (list(Y), [np.vstack([u, u[-1:]]) for u in U])
    lm = EDMD(delays=1).fit(*data).model_
    cfg = {
        "suite": {
            "validation_runs": 2,
            "validation_steps": 30,
            "model": "edmd",
            "controller": "kinematic_guarded",
            "w_d": 1e-4,
        },
        "run": {"seed": 0},
        "edmd": {"delays": 1, "degree": 1},
    }
    km = KinematicEDMD(arm, delays=1).fit(*data).model_  # the kinematic controllers' model
    val = types.SimpleNamespace(y=Y[:2], u=U[:2])

    def stage(controlled):
        ctx = types.SimpleNamespace(
            cfg=cfg,
            metrics={"suite": {"lines": [], "controller": "kinematic_guarded"}},
            st=Stages(False),
            threads=2,
            save=lambda fig, name: None,
            controlled_model=controlled,
        )
        return closed_loop_validation_stage(ctx, arm, val, {"edmd": lm}, 1.0)

    kin = stage(km)
    assert kin["model"] == "kinematic_guarded model (KinematicModel)"
    e_kin = kin["open_loop_job_set"]["mean_error_max"]
    np.testing.assert_allclose(
        e_kin, validation_errors(km, val.y, val.u)["mean_error"].max(), rtol=1e-12
    )
    assert e_kin != validation_errors(lm, val.y, val.u)["mean_error"].max()  # not the EDMD one
    for key in ("open_loop_job_set", "closed_loop_set"):
        assert kin[key]["floor_mean_error_max"] < kin[key]["mean_error_max"]


@pytest.mark.parametrize("option", ["model_only", "kinematic_guarded"])
def test_a_reset_controller_repeats_a_fresh_ones_inputs(option):
    """The suite builds one controller per seed and task and resets it before every run."""
    plant, Ys, Us = _toy_data()
    cfg = tasks.resolve_config(toy_config(models=["edmd"], suite={"controller": option}))
    lm = EDMD(**cfg["edmd"]).fit(Ys, Us).model_
    ref = Ys[1][-1]

    def run(ctrl):
        sim = plant.simulator()
        y, out = sim.y.copy(), []
        for _ in range(15):
            u = ctrl.control(y, ref)
            out.append(u)
            y = sim.step_sample(u).copy()
        return np.array(out)

    ctrl = headline_controller(cfg, plant, lm, (Ys, Us), ref)
    first = run(ctrl)
    ctrl.reset()
    np.testing.assert_array_equal(run(ctrl), first)
    fresh = headline_controller(cfg, plant, lm, (Ys, Us), ref)
    np.testing.assert_array_equal(run(fresh), first)


def test_the_suite_stage_runs_the_path_option_on_one_build_per_task(monkeypatch):
    from softkoop.path_approach import PathApproach
    from softkoop.tasks import path_builds, suite_stage

    plant, Ys, Us = _toy_data()
    cfg = tasks.resolve_config(
        toy_config(
            models=["edmd"],
            suite={"controller": "kinematic_path_qramp_direct_noise", "processes": 1},
        )
    )
    lm = EDMD(**cfg["edmd"]).fit(Ys, Us).model_
    refs = {t: {"reference": Ys[i][-1].reshape(-1, 3)} for i, t in enumerate(("tip", "C"))}
    built, ctrls = [], []
    tiny = dict(start=1.0, runs_per_step=2, run_steps=30, ramp_steps=10, approach_steps=10)

    def short_paths(*a, **k):  # a short path; the jobs counted
        pending = path_builds.PathBuilds(*a, **k, settings=tiny)
        built.extend(pending.jobs)
        return pending

    def controller(*a, **k):
        ctrls.append(path_builds.path_task_controller(*a, **k))
        return ctrls[-1]

    monkeypatch.setattr(suite_stage, "PathBuilds", short_paths)
    monkeypatch.setattr(suite_stage, "path_task_controller", controller)
    ctx = types.SimpleNamespace(
        cfg=cfg,
        metrics={},
        st=Stages(False),
        threads=1,
        save=lambda fig, name: None,
        controlled_model=None,
    )
    train = types.SimpleNamespace(y=np.stack(Ys), u=np.stack([u[:-1] for u in Us]))
    entry = suite_stage.run_suite_stage(ctx, plant, train, {"edmd": lm}, refs, Ys[0][0])
    assert built == [(0, "tip"), (0, "C")]  # one build per seed and task, the tip first
    assert len(ctrls) == 2 and all(isinstance(c, PathApproach) for c in ctrls)
    assert ctx.controlled_model is ctrls[0].model  # the validation stage's model
    assert entry["controlled_model_task"] == "tip"  # a task's local model
    lines = entry["lines"]
    assert len(lines) == 2 * len(cfg["suite"]["scenarios"])
    for r in lines:
        assert r["controller"] == "kinematic_path_qramp_direct_noise"
        assert r["path_steps"] >= 1 and r["path_build_s"] > 0 and "path_reached_alpha" in r
    assert [(p["seed"], p["task"]) for p in entry["path_identification"]] == [(0, "tip"), (0, "C")]
    assert "suite_path_identification" in ctx.st.times and "suite" in ctx.st.times
