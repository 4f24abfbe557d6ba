"""The main job (softkoop.tasks), its config, run directory, report and figures."""

import json
import pathlib

import numpy as np
import pytest
from helpers.toy_jobs import HAVE_DEEP, HAVE_EDMD, HAVE_MPC, toy_config, use_stand_in_mpc

from softkoop import references, tasks
from softkoop.tasks import arm as arm_task
from softkoop.tasks import common, plots, report, run_dir
from softkoop.config import ConfigError
from softkoop.linear_model import AffineScaler, LinearModel

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_embedded_default_config_is_the_repository_one():
    embedded = tasks.default_config_path()
    assert embedded.is_file()
    assert embedded.read_text() == (ROOT / "configs" / "arm_csu.toml").read_text()


@pytest.mark.skipif(not (HAVE_EDMD and HAVE_DEEP), reason="needs softkoop.EDMD and DeepKoopman")
def test_default_config_resolves():
    cfg = tasks.load_config()
    assert cfg["run"]["models"] == ["edmd", "deep"]
    assert cfg["mpc"]["horizon"] == 25
    assert cfg["data"]["system"]["kind"] == "arm"


@pytest.mark.parametrize(
    "section,key,fragment",
    [
        ("mpc", "horizn", "did you mean 'horizon'"),
        ("closed_loop", "duration", "closed_loop.duration"),
        ("run", "modles", "run.modles"),
    ],
)
def test_unknown_config_keys_fail_naming_them(section, key, fragment):
    cfg = toy_config(models=["deep"])
    cfg[section] = {**cfg.get(section, {}), key: 1}
    with pytest.raises(ConfigError, match=fragment.replace(".", r"\.")):
        tasks.resolve_config(cfg)


def test_unknown_keys_in_nested_tables_fail():
    cfg = toy_config(models=["deep"])
    cfg["data"]["dataset"]["n_trian"] = 3
    with pytest.raises(ConfigError, match="n_trian"):
        tasks.resolve_config(cfg)
    cfg = toy_config(models=["deep"])
    cfg["bogus"] = {}
    with pytest.raises(ConfigError, match="'bogus' is unknown"):
        tasks.resolve_config(cfg)


@pytest.mark.skipif(not HAVE_DEEP, reason="needs DeepKoopman")
def test_constructor_options_are_checked_before_running():
    cfg = toy_config(models=["deep"], deep={"options": {"lambda_one": 3.0}})
    with pytest.raises(
        ConfigError, match=r"deep\.options\.lambda_one.*not a parameter of DeepKoopman"
    ):
        tasks.resolve_config(cfg)
    cfg = toy_config(models=["deep"], deep={"options": {"seed": 3}})
    with pytest.raises(ConfigError, match="set by the pipeline"):
        tasks.resolve_config(cfg)
    with pytest.raises(ConfigError, match="run.models"):
        tasks.resolve_config(toy_config(models=["ridge"]))


def test_metrics_json_is_strict_and_nulls_missing_figures(tmp_path):
    m = {
        "tip": {"time_to_1cm_s": None, "final_error_m": np.float64(0.02)},
        "x": np.array([1.0, np.nan]),
    }
    p = report.write_metrics(tmp_path / "metrics.json", m)
    back = json.loads(p.read_text())
    assert back == {"tip": {"time_to_1cm_s": None, "final_error_m": 0.02}, "x": [1.0, None]}


def test_report_states_misses_with_measured_numbers():
    rmse = np.zeros((6, 3))
    rmse[5, 1] = 0.0071
    metrics = {
        "models": ["edmd", "deep"],
        "edmd": {
            "shape_control": {"C": {"worst_rmse_m": 0.0071, "rmse_m": rmse.tolist()}},
            "tip": {"final_error_m": 0.004, "time_to_1cm_s": 0.42},
        },
        "deep": {
            "shape_control": {"C": {"worst_rmse_m": 0.0031, "rmse_m": (rmse / 2).tolist()}},
            "tip": {"final_error_m": 0.02, "time_to_1cm_s": None},
        },
        "references": {
            "C": {
                "residual_rmse_m": 0.03,
                "max_residual_m": 0.05,
                "reachable": False,
                "tolerance_m": 0.02,
                "n_evaluations": 40,
            },
            "U": {
                "residual_rmse_m": 0.004,
                "max_residual_m": 0.009,
                "reachable": True,
                "tolerance_m": 0.02,
                "n_evaluations": 3,
                "letter_rmse_nodes_m": 0.0035,
                "u": [0.0, -0.72, 0.5],
            },
        },
        "wall_s": 12.0,
        "stage_s": {"dataset": 3.0},
    }
    text = report.render_report(metrics)
    assert "| 'C' worst TP RMSE | ≤ 5 mm | 8.40 mm | 7.10 mm | 3.10 mm |" in text
    assert "**missed**" in text and "met" in text
    assert "time to stay within 1 cm never" in text
    assert "| C | 30.00 mm | 50.00 mm | **no** (20.00 mm) | — | — | 40 |" in text
    assert "| U | 4.00 mm | 9.00 mm | yes (20.00 mm) | 3.50 mm | 0.72 | 3 |" in text
    assert "| 6 | 0 | 0.0071 | 0 |" in text  # table 4.1 layout, base point left out
    assert (
        "**Missed targets:** edmd 'C' worst TP RMSE 7.10 mm (target ≤ 5 mm); deep tip never within 1 cm "
        "(target ≤ 0.5 s; final error 20.00 mm)."
    ) in text
    assert "| 1 |" not in text


def test_report_puts_the_headline_beside_the_plant_knowledge_options():
    def line(task, seed, **fig):
        base = {"controller": "kinematic_path_qramp_direct_noise", "scenario": "nominal"}
        return {**base, "task": task, "seed": seed, "recovery_s": None, **fig}

    lines = [
        line("C", 0, worst_rmse_m=0.0031, time_to_1cm_s=None),
        line("C", 1, worst_rmse_m=0.0012, time_to_1cm_s=None),
        line("tip", 0, worst_rmse_m=2e-4, time_to_1cm_s=0.37, tip_final_m=1e-4),
        line("tip", 1, worst_rmse_m=None, time_to_1cm_s=None, error="plant diverged"),
        {**line("C", 0, worst_rmse_m=0.05, time_to_1cm_s=None), "scenario": "mismatch"},
    ]
    metrics = {
        "edmd": {
            "shape_control": {"C": {"worst_rmse_m": 2e-5}},
            "tip": {"final_error_m": 6e-5, "time_to_1cm_s": 0.41},
        },
        "suite": {
            "controller": "kinematic_path_qramp_direct_noise",
            "model": "edmd",
            "seeds": [0, 1],
            "scenarios": ["nominal", "mismatch"],
            "lines": lines,
            "summary": {},
            "path_identification": [
                {
                    "seed": 0,
                    "task": "tip",
                    "path_reached_alpha": 1.0,
                    "path_steps": 15,
                    "path_build_s": 61.4,
                },
            ],
        },
    }
    text = report.render_report(metrics)
    assert (
        "| figure | target | thesis | headline `kinematic_path_qramp_direct_noise` (nominal) | edmd |"
        in text
    )
    assert "| 'C' worst TP RMSE | ≤ 5 mm | 8.40 mm | 3.10 mm | 0.02 mm |" in text  # worst seed
    assert "| tip time to 1 cm | ≤ 0.5 s | ≈ 0.5 s | failed | 0.41 s |" in text  # seed 1 failed
    assert "own closed-loop rounds along a path" in text
    assert "seed 0 tip α 1.00, 15 steps, 61 s." in text


def test_report_lists_the_plain_mpc_misses_beside_the_feedforward_figures():
    metrics = {
        "models": ["edmd"],
        "closed_loop": {"feedforward_tasks": ["tip", "U"]},
        "edmd": {
            "shape_control": {"U": {"worst_rmse_m": 0.0001}},
            "tip": {"final_error_m": 1e-4, "time_to_1cm_s": 0.41},
            "without_feedforward": {
                "shape_control": {"U": {"worst_rmse_m": 0.0134}},
                "tip": {"final_error_m": 0.003, "time_to_1cm_s": 0.68},
            },
        },
    }
    text = report.render_report(metrics)
    assert "**Missed targets:** none." in text
    assert (
        "**Missed by the plain-MPC comparison (no feedforward):** edmd plain MPC 'U' worst TP RMSE 13.40 mm "
        "(target ≤ 5 mm); edmd plain MPC tip within 1 cm after 0.68 s (target ≤ 0.5 s; final error 3.00 mm)."
    ) in text


def test_figures_from_synthetic_arrays(tmp_path, rng):
    t = np.arange(51) * 0.01
    ref = np.stack([np.zeros(6), np.zeros(6), np.linspace(0, 1, 6)], axis=1)
    y = np.repeat(ref.ravel()[None], 51, axis=0) + 1e-3 * rng.standard_normal((51, 18))
    figs = {
        "shapes": plots.plot_shapes(
            {
                "C": {"reference": ref, "models": {"edmd": y[-1], "deep": y[-2]}},
                "U": {"reference": ref, "final": y[-1], "target": ref},
            }
        ),
        "tip": plots.plot_tip_distance(t, {"edmd": np.linspace(0.5, 0.001, 51)}),
        "err": plots.plot_tracking_errors(t, y, ref),
        "bars": plots.plot_rmse_bars(
            {"C": np.abs(rng.standard_normal((6, 3))) * 1e-3}, target_m=0.005
        ),
        "pred": plots.plot_prediction_error(t, {"max": np.linspace(1e-3, 3e-3, 51)}),
        "traces": plots.plot_prediction_traces(t, y, {"edmd": y + 1e-3}),
        "grid": plots.plot_grid_shapes(
            {
                "fold": {
                    "reference": ref,
                    "final": y[-1],
                    "t": t,
                    "rmse": np.full(51, 1e-3),
                    "rmse_percent": 0.4,
                }
            }
        ),
        "timing": plots.plot_timing(
            [1, 10, 100], [1e-3, 1e-2, 1e-1], [1e-5, 1e-4, 1e-3], thesis=report.THESIS["table_2_3"]
        ),
    }
    for i, (name, fig) in enumerate(figs.items()):
        formats = ("png", "pdf") if i == 0 else ("png",)  # PDF once: it is the slow backend
        paths = plots.save_figure(fig, tmp_path, name, formats)
        assert [p.suffix for p in paths] == [f".{f}" for f in formats]
        assert all(p.stat().st_size > 1000 for p in paths)
    with pytest.raises(ValueError, match="shapes"):
        plots.plot_shapes({})


def test_validation_errors_zero_for_the_exact_model(rng):
    # a linear system that is exactly a LinearModel with a delay-free identity lift
    A = np.diag(rng.uniform(0.5, 0.9, 6))
    B = rng.standard_normal((6, 2)) * 0.1
    lm = LinearModel(
        A,
        B,
        np.eye(6),
        y_scaler=AffineScaler(np.zeros(6), np.full(6, 2.0)),
        u_scaler=AffineScaler.identity(2),
        lift=lambda y, u: y[-1],
        n_delays=0,
    )
    U = rng.uniform(-1, 1, (3, 20, 2))
    Y = np.zeros((3, 21, 6))
    for b in range(3):
        z = rng.standard_normal(6) * 0.5
        Y[b, 0] = 2.0 * z
        for k in range(20):
            z = A @ z + B @ U[b, k]
            Y[b, k + 1] = 2.0 * z
    v = common.validation_errors(lm, Y, U)
    assert v["error_mean_t"].shape == (3, 21)
    assert v["mean_error"].max() < 1e-13
    Y[1, 10:] += 0.01  # a 1 cm offset on all 6 channels of one trajectory from sample 10 on
    v = common.validation_errors(lm, Y, U)
    assert v["error_mean_t"][1, -1] == pytest.approx(0.01, rel=1e-9)  # eq. 2.14 with L = 1


@pytest.mark.skipif(
    not (HAVE_MPC and (HAVE_EDMD or HAVE_DEEP)), reason="needs DenseMPC and an identifier"
)
def test_pipeline_end_to_end_on_the_stand_in_arm(tmp_path, monkeypatch):
    out = tmp_path / "run"
    res = tasks.run(toy_config(), out, progress=False)
    m = json.loads((out / "metrics.json").read_text())
    assert m == res.metrics
    for name in m["models"]:
        assert m[name]["shape_control"]["C"]["worst_rmse_m"] >= 0
        assert m[name]["tip"]["final_error_m"] >= 0
    assert m["shape_control"] == m[m["models"][0]]["shape_control"]
    assert m["wall_s"] > 0
    assert (out / "report.md").read_text().startswith("# softkoop run: toy")
    assert (out / "figures" / "shapes_csu.png").is_file()
    # the headline: the model-only controller's suite, one line per task x scenario x seed
    suite = m["suite"]
    assert suite["controller"] == "kinematic_sensor_noise" and suite["seeds"] == [0]
    runs = {(r["task"], r["scenario"]) for r in suite["lines"]}
    assert runs == {(t, s) for t in ("tip", "C") for s in ("nominal", "input_bias")}
    for r in suite["lines"]:
        assert "error" not in r and r["worst_rmse_m"] >= 0 and r["ctrl_ms_median"] > 0
    entry = suite["summary"]["C"]["input_bias"]
    assert entry["seeds"] == 1 and entry["worst_rmse_m"]["median"] == entry["worst_rmse_m"]["worst"]
    text = (out / "report.md").read_text()
    assert text.index("Headline: the model-only controller") < text.index("use plant knowledge")
    assert "| kinematic_sensor_noise | C | input_bias | 1 |" in text
    assert "Controller `kinematic_sensor_noise` (suite.controller)" in text
    for task in ("tip", "C"):
        assert (out / "figures" / f"suite_recovery_{task}.png").is_file()
    with pytest.raises(run_dir.RunDirectoryExists):
        tasks.run(toy_config(), out, progress=False)


@pytest.mark.skipif(not HAVE_DEEP, reason="needs DeepKoopman")
def test_pipeline_wiring_with_stand_in_controller(tmp_path, monkeypatch):
    """The whole job on the stand-in arm with the deep model and a least-squares MPC stand-in,
    so the wiring (stages, metrics keys, figures, report) is tested whatever is built."""
    standins = use_stand_in_mpc(monkeypatch)
    out = tmp_path / "run"
    res = tasks.run(
        toy_config(models=["deep"], run={"tasks": ["tip", "C", "S", "U"]}), out, progress=False
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m == res.metrics
    for letter in "CSU":
        assert (
            m["deep"]["shape_control"][letter]["worst_rmse_m"]
            == m["shape_control"][letter]["worst_rmse_m"]
        )
        assert len(m["deep"]["shape_control"][letter]["rmse_m"]) == 6
    assert set(m["tip"]) >= {"final_error_m", "time_to_1cm_s"}
    assert set(m["references"]) == {"tip", "C", "S", "U"}
    assert m["deep"]["identification"]["validation_mean_error_max"] > 0
    assert set(m["stage_s"]) >= {"dataset", "deep", "references", "closed_loop", "figures"}
    arrays = np.load(out / "arrays.npz")
    ref_c = arrays["reference_C"]
    # the letter reference is the plant's steady state under the shot inputs
    toy = standins.ToyArm()
    np.testing.assert_allclose(ref_c, toy.steady(arrays["u_star_C"])[0], atol=1e-6)
    for f in ("shapes_csu", "tip_distance", "timing", "rmse_bars_deep", "prediction_error_deep"):
        assert (out / "figures" / f"{f}.png").is_file()
    text = (out / "report.md").read_text()
    assert "'S' worst TP RMSE" in text and "References by shooting" in text


@pytest.mark.skipif(not (HAVE_MPC and HAVE_EDMD), reason="needs DenseMPC and EDMD")
def test_grid_job_on_the_stand_in(tmp_path, monkeypatch):
    """The grid job's wiring: surface targets, force fit, MPC + integral action, % of edge."""
    cfg = {
        "run": {
            "job": "grid",
            "name": "toygrid",
            "threads": 1,
            "models": ["edmd"],
            "shapes": ["fold", "franke"],
        },
        "data": {
            "system": {"kind": "custom", "factory": "helpers.standins:make_toy_arm"},
            "schedule": {"kind": "piecewise", "hold": 0.1, "amplitude": 0.3},
            "dataset": {"n_train": 10, "n_validation": 2, "n_steps": 60, "chunk_size": 6},
        },
        "edmd": {"delays": 1, "degree": 1},  # the stand-in's lag needs one delay
        "references": {
            "amplitude": 0.05,
            "settle_s": 0.3,
            "final_settle_s": 0.5,
            "max_iterations": 3,
        },
        "control": {"integral_gain": 0.2},
        "closed_loop": {"duration_s": 0.4},
        "figures": {"formats": ["png"]},
    }
    with pytest.raises(ConfigError, match="control.horizn"):
        tasks.resolve_config({**cfg, "control": {"horizn": 3}})
    res = tasks.run(cfg, tmp_path / "grid", progress=False)
    m = res.metrics
    for shape in (
        "fold",
        "franke",
    ):  # (the bowl is flat on the stand-in's single rod: nothing to track)
        g = m["grid"]["shapes"][shape]
        assert g["rmse_percent"] == g["rmse_percent_of_edge"] >= 0
        assert g["rmse_m"] <= g["initial_rmse_m"] + 1e-12  # the loop moved towards the reference
    assert m["references"]["fold"]["n_evaluations"] > 0
    assert (tmp_path / "grid" / "figures" / "grid_shapes.png").is_file()
    assert "grid fold steady RMSE" in (tmp_path / "grid" / "report.md").read_text()


@pytest.mark.skipif(
    not (HAVE_EDMD and HAVE_DEEP and HAVE_MPC), reason="needs EDMD, DeepKoopman, DenseMPC"
)
@pytest.mark.parametrize(
    "name", ["arm_csu", "grid4", "thesis_edmd_arm", "thesis_deep_arm", "thesis_grid4"]
)
def test_shipped_configs_resolve(name):
    cfg = tasks.load_config(ROOT / "configs" / f"{name}.toml")
    assert cfg["run"]["job"] == ("grid" if "grid" in name else "arm")


def test_report_says_when_the_tip_target_is_unreachable():
    metrics = {
        "models": ["edmd"],
        "edmd": {
            "tip": {
                "target_m": [0.1, 0.2, 0.3],
                "final_error_m": 0.5,
                "time_to_1cm_s": None,
                "target_reachable": False,
                "best_achievable_m": 0.27,
                "tracked_reference_m": [0.25, 0.42, 0.35],
                "final_error_to_tracked_m": 0.002,
                "time_to_1cm_of_tracked_s": 1.5,
            }
        },
    }
    text = report.render_report(metrics)
    assert "**not reachable**" in text and "270.00 mm from it" in text
    assert "within 1 cm of it after 1.50 s" in text
    assert "| tip time to 1 cm of the reachable reference | — | — | 1.50 s |" in text


def test_model_steady_state_matches_a_rollout(rng):
    A = np.diag(rng.uniform(0.3, 0.9, 6))
    B = rng.standard_normal((6, 3))
    lm = LinearModel(
        A,
        B,
        np.eye(6),
        y_scaler=AffineScaler(np.zeros(6), np.full(6, 0.5)),
        u_scaler=AffineScaler(np.zeros(3), np.full(3, 2.0)),
        lift=lambda y, u: y[-1],
        n_delays=0,
    )
    rest = rng.standard_normal(6)
    U = rng.uniform(-1, 1, (4, 3))
    got = references.model_steady(lm, rest, 30)(U)
    for i, u in enumerate(U):
        z = lm.lift_history(rest[None], np.zeros((0, 3)))
        ys = lm.simulate(z, np.repeat(lm.u_scaler.transform(u)[None], 30, axis=0))
        np.testing.assert_allclose(
            got[i].ravel(), lm.y_scaler.inverse_transform(ys[-1]), rtol=1e-12, atol=1e-12
        )


def test_default_config_uses_the_calibrated_arm_and_task_local_models():
    cfg = tasks.load_config()
    assert cfg["data"]["system"]["overrides"]["torque_scale"] == 80.0
    assert cfg["references"]["planar"] and cfg["references"]["input_bound"] == 1.0
    assert cfg["references"]["tip_selection"] == "holdable"  # the suite's tip rule
    assert cfg["local"]["enabled"] and set(cfg["local"]["iterate_tasks"]) == {"tip", "U"}


def test_local_identification_config_is_checked():
    with pytest.raises(ConfigError, match="local.iterate_tasks"):
        tasks.resolve_config(toy_config(models=["deep"], local={"iterate_tasks": ["Q"]}))
    with pytest.raises(ConfigError, match="local.end_scale"):
        tasks.resolve_config(toy_config(models=["deep"], local={"end_scale": [1.2, 0.9]}))
    with pytest.raises(ConfigError, match="local.n_trajectoris"):
        tasks.resolve_config(toy_config(models=["deep"], local={"n_trajectoris": 3}))


@pytest.mark.skipif(not (HAVE_MPC and HAVE_EDMD), reason="needs DenseMPC and EDMD")
def test_task_local_models_drive_the_closed_loop(tmp_path, monkeypatch):
    """With [local] on, each task's closed loop runs on its own EDMD fitted on data around its
    reference inputs (plus closed-loop rounds where configured), and the metrics say so."""
    cfg = toy_config(
        models=["edmd"],
        run={"tasks": ["C", "S"]},
        local={
            "enabled": True,
            "n_trajectories": 4,
            "duration_s": 0.4,
            "iterations": 1,
            "iterate_tasks": ["S"],
            "runs_per_iteration": 2,
        },
        closed_loop={
            "integral_gain": 0.05,
            "integral_projection": True,
            "reference_ramp_s": 0.1,
            "shape_duration_s": 0.3,
        },
    )
    seen = []
    real = arm_task._closed_loop_task

    def spy(cfg_, model, lm, task, ref, rest, **kw):
        seen.append((task, id(lm), kw.get("noise") is not None))
        return real(cfg_, model, lm, task, ref, rest, **kw)

    monkeypatch.setattr(arm_task, "_closed_loop_task", spy)
    res = tasks.run(cfg, tmp_path / "run", progress=False)
    loc = res.metrics["edmd"]["local_identification"]
    assert loc["C"] == {"n_trajectories": 4, "n_samples": 4 * 40, "closed_loop_rounds": 0}
    assert loc["S"]["closed_loop_rounds"] == 1 and loc["S"]["n_trajectories"] == 4 + 2
    # exploration runs only for S; the final runs of C and S use two different (local) models
    assert [t for t, _, noisy in seen if noisy] == ["S", "S"]
    final = {t: lm for t, lm, noisy in seen[-2:]}
    assert set(final) == {"C", "S"} and final["C"] != final["S"]
    for t in ("C", "S"):
        assert res.metrics["shape_control"][t]["worst_rmse_m"] >= 0


def test_planar_references_on_the_physics_arm():
    """The tip set point is reached exactly (rotated planar equilibrium held on the plant) and a
    letter's residual is the plant's, over the tracking points and over every node."""
    from types import SimpleNamespace

    rod = pytest.importorskip("softkoop.rod")
    from softkoop import shapes

    arm = rod.soft_arm(torque_scale=80.0)
    cfg = tasks.resolve_config(
        toy_config(
            models=["deep"], references={"planar": True, "planar_starts": 8, "final_settle_s": 3.0}
        )
    )
    ctx = SimpleNamespace(cfg=cfg, threads=2)
    steady = shapes.rod_steady_state(arm, damping_constant=2.5, settle_s=2.5, threads=2)
    target = np.zeros((6, 3))
    target[-1] = [0.1, 0.2, 0.3]
    w = np.r_[np.zeros(5), 1.0]
    tip = arm_task._shoot_planar_reference(ctx, steady, "tip", target, w)
    assert tip.reachable and tip.residual_rmse_m < 1e-6
    np.testing.assert_allclose(tip.reference[-1], [0.1, 0.2, 0.3], atol=1e-6)
    assert np.abs(tip.u).max() <= 1.0
    # (normal, binormal) = (-sin φ, cos φ)·Y: one bending plane through the target's azimuth
    Y = tip.u[5:] / np.cos(tip.info["azimuth_rad"])
    np.testing.assert_allclose(tip.u[:5], -np.sin(tip.info["azimuth_rad"]) * Y, atol=1e-12)
    # 'fastest': of the exact solutions, the one whose constant hold gets within 1 cm soonest
    cfg_f = tasks.resolve_config(
        toy_config(
            models=["deep"],
            references={
                "planar": True,
                "planar_starts": 12,
                "final_settle_s": 3.0,
                "tip_selection": "fastest",
                "tip_candidates": 4,
            },
            closed_loop={"tip_duration_s": 1.5},
        )
    )
    # the candidates are held on the plant (its own damping), not on the damped copy `steady` uses
    fast = arm_task._shoot_planar_reference(
        SimpleNamespace(cfg=cfg_f, threads=2), steady, "tip", target, w, plant=arm
    )
    assert fast.reachable
    np.testing.assert_allclose(fast.reference[-1], [0.1, 0.2, 0.3], atol=1e-6)
    t_ol = fast.info["open_loop_time_to_1cm_s"]
    if t_ol is not None:  # held open loop on the plant, the tip is within 1 cm from then to the end
        held = arm.simulate(np.repeat(fast.u[None], 150, axis=0))
        d = np.linalg.norm(held.tracking[:, -1] - [0.1, 0.2, 0.3], axis=1)
        k = int(round(t_ol / 0.01))
        assert d.shape == (151,) and d[k:].max() <= 0.01 + 1e-9 and d[k - 1] > 0.01  # d[0]: rest
    s = np.linspace(0.0, 1.0, 6)
    tgt_u = shapes.letter_curve("U", s)
    u_ref = arm_task._shoot_planar_reference(ctx, steady, "U", tgt_u, np.r_[0.0, np.ones(5)])
    assert np.abs(u_ref.u[:5]).max() == 0.0 and np.abs(u_ref.reference[:, 1]).max() < 1e-12
    d = np.linalg.norm(u_ref.reference - tgt_u, axis=1)
    assert u_ref.residual_rmse_m == pytest.approx(np.sqrt(np.mean(d[1:] ** 2)))
    assert u_ref.info["planar_statics_vs_physics_m"] < 1e-5
    assert u_ref.info["letter_rmse_nodes_m"] < 0.01  # an inverted U within 1 cm RMS at every node


def test_holdable_tip_selection_takes_the_suites_most_holdable_equilibrium(monkeypatch):
    """'holdable': the reference is stable_tip_reference's exact equilibrium as it is (on the
    plant, multi-start seeded by run.seed), the shot inputs its inputs; with no candidate that
    reaches the set point the job falls back to the planar solution and warns."""
    from types import SimpleNamespace

    rod = pytest.importorskip("softkoop.rod")
    from softkoop import shapes
    from softkoop.tasks import stable_tip

    arm = rod.soft_arm(torque_scale=80.0)
    cfg = tasks.resolve_config(
        toy_config(
            models=["deep"],
            run={"seed": 3},
            references={"planar": True, "planar_starts": 8, "tip_selection": "holdable"},
        )
    )
    ctx = SimpleNamespace(cfg=cfg, threads=2)
    steady = shapes.rod_steady_state(arm, damping_constant=2.5, settle_s=2.5, threads=2)
    target = np.zeros((6, 3))
    target[-1] = [0.1, 0.2, 0.3]
    w = np.r_[np.zeros(5), 1.0]
    ref = np.linspace(0.0, 1.0, 18)
    ref[-3:] = [0.1005, 0.2, 0.3]  # an equilibrium's tip within the check's tolerance
    calls = []

    def held(model, tip, **kw):
        calls.append((model, tuple(tip), kw))
        return stable_tip.StableTipReference(
            reference=ref if len(calls) == 1 else None,
            inputs=np.full(10, 0.3),
            stable=False,
            tip_error_m=0.2,
            drift_m=0.1,
            n_candidates=7,
            n_stable=0,
            growth_per_s=4.8,
        )

    monkeypatch.setattr(stable_tip, "stable_tip_reference", held)
    res = arm_task._shoot_planar_reference(ctx, steady, "tip", target, w, plant=arm)
    model, tip, kw = calls[0]
    assert model is arm and tip == (0.1, 0.2, 0.3)  # held on the plant itself
    assert kw["seeds"] == (3,) and kw["input_bound"] == 1.0
    np.testing.assert_array_equal(res.reference, ref.reshape(6, 3))  # not moved to the target
    np.testing.assert_array_equal(res.u, np.full(10, 0.3))
    assert res.info["method"] == "holdable" and res.info["out_of_plane_growth_per_s"] == 4.8
    assert res.reachable and res.residual_rmse_m == pytest.approx(5e-4)
    with pytest.warns(UserWarning, match="no exact equilibrium reaches"):
        fallback = arm_task._shoot_planar_reference(ctx, steady, "tip", target, w, plant=arm)
    assert fallback.info["method"] == "planar"
    np.testing.assert_allclose(fallback.reference[-1], [0.1, 0.2, 0.3], atol=1e-6)


@pytest.mark.skipif(
    not (HAVE_MPC and HAVE_EDMD and HAVE_DEEP), reason="needs DenseMPC, EDMD and DeepKoopman"
)
def test_task_local_deep_bank_is_trained_on_the_edmd_bank_data(tmp_path, monkeypatch):
    """With [local] deep = true every task also gets a DeepKoopman trained on the same local data
    set as its EDMD (closed-loop rounds included), exported state-inclusive, and the deep closed
    loop of that task runs on it rather than on the global deep model."""
    cfg = toy_config(
        models=["edmd", "deep"],
        run={"tasks": ["C", "S"]},
        local={
            "enabled": True,
            "deep": True,
            "deep_epochs": 2,
            "n_trajectories": 4,
            "duration_s": 0.4,
            "iterations": 1,
            "iterate_tasks": ["S"],
            "runs_per_iteration": 2,
        },
        closed_loop={"reference_ramp_s": 0.1, "shape_duration_s": 0.3},
    )
    seen = []
    real = arm_task._closed_loop_task

    def spy(cfg_, model, lm, task, ref, rest, **kw):
        if kw.get("noise") is None:
            seen.append((task, lm))
        return real(cfg_, model, lm, task, ref, rest, **kw)

    monkeypatch.setattr(arm_task, "_closed_loop_task", spy)
    res = tasks.run(cfg, tmp_path / "run", progress=False)
    edmd_loc = res.metrics["edmd"]["local_identification"]
    deep_loc = res.metrics["deep"]["local_identification"]
    for t in ("C", "S"):
        assert deep_loc[t]["n_trajectories"] == edmd_loc[t]["n_trajectories"]
        assert deep_loc[t]["n_samples"] == edmd_loc[t]["n_samples"]
        assert deep_loc[t]["epochs"] == 2 and deep_loc[t]["koopman"]["norm"] > 0
        assert np.isfinite(res.metrics["deep"]["shape_control"][t]["worst_rmse_m"])
    # closed loops: edmd C, edmd S, deep C, deep S; the deep ones use state-inclusive models whose
    # C is an exact selection of the outputs, one model per task
    deep_models = [lm for _, lm in seen[2:]]
    assert len(deep_models) == 2 and deep_models[0] is not deep_models[1]
    for lm in deep_models:
        C = np.asarray(lm.C)
        p = C.shape[0]
        np.testing.assert_array_equal(C[:, :p], np.eye(p))
        assert not np.any(C[:, p:])


def test_feedforward_and_deep_round_config_is_checked():
    with pytest.raises(ConfigError, match="closed_loop.feedforward_tasks"):
        tasks.resolve_config(
            toy_config(models=["deep"], closed_loop={"feedforward_tasks": ["tip", "W"]})
        )
    with pytest.raises(ConfigError, match="local.deep_iterate_tasks"):
        tasks.resolve_config(toy_config(models=["deep"], local={"deep_iterate_tasks": ["V"]}))
    with pytest.raises(ConfigError, match="mpc.feedforward_r"):
        tasks.resolve_config(toy_config(models=["deep"], mpc={"feedforward_r": 0.0}))
    cfg = tasks.load_config(None)
    assert cfg["closed_loop"]["feedforward_tasks"] == ["tip", "C", "S", "U"]
    assert cfg["closed_loop"]["compare_without_feedforward"] is True


@pytest.mark.skipif(not (HAVE_MPC and HAVE_EDMD), reason="needs DenseMPC and EDMD")
def test_feedforward_tasks_apply_the_shot_inputs_and_report_plain_mpc_beside(tmp_path, monkeypatch):
    """A feedforward task starts with its shot inputs open loop (the tip: held from the first
    sample), the MPC then runs along the recorded response; the plain-MPC run on the same model
    is reported as <model>.without_feedforward, and the report says which tasks used which."""
    cfg = toy_config(
        models=["edmd"],
        closed_loop={
            "feedforward_tasks": ["tip", "C"],
            "feedforward_open_loop_s": 0.05,
            "reference_ramp_s": 0.1,
            "feedforward_authority": 0.05,
        },
        mpc={"feedforward_r": 1e-4},
    )
    res = tasks.run(cfg, tmp_path / "run", progress=False)
    m = res.metrics
    assert m["closed_loop"]["feedforward_tasks"] == ["tip", "C"]
    arrays = np.load(tmp_path / "run" / "arrays.npz")
    np.testing.assert_array_equal(
        arrays["edmd_tip_u"][:5], np.repeat(arrays["u_star_tip"][None], 5, axis=0)
    )
    # the letter's feedforward is a ramp to u* over reference_ramp_s (10 samples here)
    np.testing.assert_allclose(
        arrays["edmd_C_u"][:5], np.arange(1, 6)[:, None] * arrays["u_star_C"][None] / 10, atol=1e-12
    )
    # feedforward_authority: the MPC stays within the range the feedforward spans ± 0.05
    u_star = arrays["u_star_tip"]
    u_tip = arrays["edmd_tip_u"]
    assert np.all(u_tip >= np.minimum(u_star, 0) - 0.05 - 1e-9) and np.all(
        u_tip <= np.maximum(u_star, 0) + 0.05 + 1e-9
    )
    wf = m["edmd"]["without_feedforward"]
    assert wf["shape_control"]["C"]["worst_rmse_m"] >= 0 and "time_to_1cm_s" in wf["tip"]
    assert "feedforward_time_to_1cm_s" in m["references"]["tip"]
    text = (tmp_path / "run" / "report.md").read_text()
    assert "plain MPC (no feedforward)" in text and "Tasks tip, C track a feedforward" in text


@pytest.mark.skipif(
    not (HAVE_MPC and HAVE_EDMD and HAVE_DEEP), reason="needs DenseMPC, EDMD and DeepKoopman"
)
def test_deep_driven_rounds_add_runs_of_the_deep_controller(tmp_path, monkeypatch):
    """local.deep_iterations: the deep model of a listed task drives that task on the plant (with
    exploration noise), the runs join its data set and training continues from the weights."""
    cfg = toy_config(
        models=["edmd", "deep"],
        run={"tasks": ["C"]},
        local={
            "enabled": True,
            "deep": True,
            "deep_epochs": 2,
            "n_trajectories": 4,
            "duration_s": 0.4,
            "iterations": 0,
            "deep_iterations": 1,
            "deep_iterate_tasks": ["C"],
            "deep_runs_per_iteration": 2,
            "deep_round_epochs": 1,
        },
        closed_loop={"reference_ramp_s": 0.1, "shape_duration_s": 0.3},
    )
    noisy = []
    real = arm_task._closed_loop_task

    def spy(cfg_, model, lm, task, ref, rest, **kw):
        if kw.get("noise") is not None:
            noisy.append((task, lm))
        return real(cfg_, model, lm, task, ref, rest, **kw)

    monkeypatch.setattr(arm_task, "_closed_loop_task", spy)
    res = tasks.run(cfg, tmp_path / "run", progress=False)
    deep_loc = res.metrics["deep"]["local_identification"]["C"]
    edmd_loc = res.metrics["edmd"]["local_identification"]["C"]
    assert edmd_loc["n_trajectories"] == 4 and edmd_loc["closed_loop_rounds"] == 0
    assert deep_loc["closed_loop_rounds"] == 1 and deep_loc["n_trajectories"] == 4 + 2
    assert deep_loc["epochs"] == 2 + 1
    # the exploring runs were driven by a state-inclusive (deep) model, not by the EDMD one
    assert [t for t, _ in noisy] == ["C", "C"]
    p = np.asarray(noisy[0][1].C).shape[0]
    np.testing.assert_array_equal(np.asarray(noisy[0][1].C)[:, :p], np.eye(p))
    assert np.isfinite(res.metrics["deep"]["shape_control"]["C"]["worst_rmse_m"])


@pytest.mark.skipif(not HAVE_DEEP, reason="needs DeepKoopman")
def test_deep_stage2_config_is_checked_before_running():
    for stage2, fragment in (
        ({"lr": 1e-4}, r"deep\.stage2\.epochs.*positive integer"),
        ({"epochs": 0}, r"deep\.stage2\.epochs"),
        ({"epochs": 2, "n_steps": 2.5}, r"deep\.stage2\.n_steps"),
        ({"epochs": 2, "lr_shedule": "cosine"}, r"deep\.stage2\.lr_shedule.*allowed:.*lr_schedule"),
    ):
        with pytest.raises(ConfigError, match=fragment):
            tasks.resolve_config(toy_config(models=["deep"], deep={"stage2": stage2}))


@pytest.mark.skipif(not HAVE_DEEP, reason="needs DeepKoopman")
def test_deep_stage2_continues_training_on_whole_trajectories(tmp_path, monkeypatch):
    use_stand_in_mpc(monkeypatch)
    cfg = toy_config(
        models=["deep"],
        run={"tasks": ["tip"]},
        deep={"options": {"n_delays": 1, "n_steps": 4}, "stage2": {"epochs": 2, "lr": 1e-4}},
    )
    m = tasks.run(cfg, tmp_path / "run", progress=False).metrics
    assert m["deep"]["training"]["epochs"] == 3 + 2
    assert m["deep"]["training"]["stage2_n_steps"] == 80 - 1  # n_steps inputs, one delay
