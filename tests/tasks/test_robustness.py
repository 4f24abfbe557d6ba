"""softkoop.tasks.robustness: the suite's configuration and a tiny run on the physics plant."""

import json

import numpy as np
import pytest

from softkoop.tasks.robustness import SuiteConfig, run_suite
from softkoop.tasks.robustness_models import IdentificationSettings

KEYS = {
    "task",
    "scenario",
    "seed",
    "controller",
    "worst_rmse_m",
    "time_to_1cm_s",
    "recovery_s",
    "ctrl_ms_median",
    "ctrl_ms_max",
    "qp_failures",
}


def test_config_defaults_and_bad_values():
    arm = SuiteConfig()
    assert arm.tasks == ("tip", "C", "S", "U") and arm.load_n == 2.0
    grid = SuiteConfig(system="grid")
    assert grid.tasks == ("fold", "bowl", "franke") and grid.load_n == 0.5
    assert grid.identification.delays == 0 and grid.ramp_s("fold") == 0.0
    assert IdentificationSettings.for_system("arm", n_train=5, w_d=None).n_train == 5
    with pytest.raises(ValueError, match="tasks"):
        SuiteConfig(system="grid", tasks=("C",))
    with pytest.raises(ValueError, match="scenarios"):
        SuiteConfig(scenarios=("wind",))
    with pytest.raises(ValueError, match="controllers"):
        SuiteConfig(controllers=("pid",))
    with pytest.raises(ValueError, match="step_s"):
        SuiteConfig(duration_s=1.0, step_s=2.0)
    with pytest.raises(ValueError, match="system"):
        SuiteConfig(system="snake")


def test_tiny_suite_run_on_the_arm():
    cfg = SuiteConfig(
        tasks=("C",),
        scenarios=("nominal", "input_bias"),
        seeds=(0,),
        duration_s=0.3,
        step_s=0.15,
        final_window_s=0.1,
        identification=IdentificationSettings(n_train=4, n_steps=100, hold_s=0.2),
    )
    seen = []
    lines = run_suite(cfg, stamp={"commit": "x"}, on_run=lambda r, Y, ref: seen.append(Y.shape))
    assert [(r["task"], r["scenario"]) for r in lines] == [("C", "nominal"), ("C", "input_bias")]
    for r in lines:
        assert KEYS <= set(r) and r["commit"] == "x" and "error" not in r
        assert r["controller"] == "model_only" and r["worst_rmse_m"] > 0
        assert r["ctrl_ms_median"] > 0 and r["qp_failures"] >= 0
        json.dumps(r)
    assert seen == [(31, 18), (31, 18)]
    assert lines[0]["recovery_s"] is None
    # the bias changes the run after the step (same seed, same model, same reference)
    assert lines[0]["worst_rmse_m"] != lines[1]["worst_rmse_m"]
    assert np.isfinite(lines[1]["worst_rmse_m"])


def test_a_controller_that_cannot_be_built_is_a_recorded_line(monkeypatch):
    from softkoop.tasks import robustness

    def refuse(*a, **k):
        raise ValueError("disturbance: the augmented model is not detectable")

    monkeypatch.setattr(robustness, "make_controller", refuse)
    cfg = SuiteConfig(
        tasks=("C",),
        scenarios=("nominal",),
        seeds=(0,),
        duration_s=0.2,
        step_s=0.1,
        identification=IdentificationSettings(n_train=4, n_steps=100, hold_s=0.2),
    )
    (line,) = run_suite(cfg)
    assert line["worst_rmse_m"] is None and "not detectable" in line["error"]
    assert line["error"].startswith("controller: ValueError")


def test_path_options_of_the_same_rounds_share_one_identification(monkeypatch):
    from types import SimpleNamespace

    from softkoop.tasks import path_builds

    calls, built = [], []

    def fake_path(fit, model, data, reference, seed, *, option, progress, settings):
        calls.append(option)
        return data, SimpleNamespace(model=None, reached_alpha=1.0, steps=[], Y=[None]), None

    def refuse(*a, option, **k):
        built.append(option)
        raise ValueError("not built in this test")

    monkeypatch.setattr(path_builds, "path_local_data", fake_path)
    monkeypatch.setattr(path_builds, "path_controller", refuse)
    cfg = SuiteConfig(
        tasks=("C",),
        scenarios=("nominal",),
        seeds=(0,),
        controllers=("kinematic_path_qramp", "kinematic_path_qramp_direct"),
        duration_s=0.2,
        step_s=0.1,
        identification=IdentificationSettings(n_train=4, n_steps=100, hold_s=0.2),
    )
    lines = run_suite(cfg)
    assert calls == ["kinematic_path_qramp"]  # one build for both task runs
    assert built == ["kinematic_path_qramp", "kinematic_path_qramp_direct"]
    assert [r["controller"] for r in lines] == list(cfg.controllers)
