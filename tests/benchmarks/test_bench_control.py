"""benchmarks/bench_control.py: a thin CLI over softkoop.tasks.robustness (flags → SuiteConfig,
JSON lines appended, the page regenerated)."""

import importlib.util
import json
import pathlib

_root = pathlib.Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "bench_control", _root / "benchmarks" / "bench_control.py"
)
bc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bc)


def test_flags_reach_the_suite_and_lines_are_written(tmp_path, monkeypatch):
    got = {}

    def fake_run_suite(cfg, *, stamp, on_line, log):
        got["cfg"] = cfg
        rec = {
            "controller": "model_only",
            "task": "fold",
            "scenario": "tip_load",
            "seed": 1,
            "worst_rmse_m": 0.001,
            "time_to_1cm_s": None,
            "recovery_s": 0.2,
            "rmse_percent_of_edge": 0.4,
            "ctrl_ms_median": 5.0,
            "ctrl_ms_max": 9.0,
            "ctrl_ms_p99": 8.0,
            "qp_failures": 0,
            **stamp,
        }
        on_line(rec)
        return [rec]

    monkeypatch.setattr(bc, "run_suite", fake_run_suite)
    monkeypatch.syspath_prepend(str(_root / "benchmarks"))
    out, page = tmp_path / "c.jsonl", tmp_path / "c.md"
    argv = [
        "--system",
        "grid",
        "--quick",
        "--scenarios",
        "nominal",
        "tip_load",
        "--n-train",
        "6",
        "--out",
        str(out),
        "--page",
        str(page),
    ]
    assert bc.main(argv) == 0
    cfg = got["cfg"]
    assert cfg.system == "grid" and cfg.seeds == (0, 1) and cfg.tasks == ("fold", "bowl", "franke")
    assert cfg.scenarios == ("nominal", "tip_load") and cfg.identification.n_train == 6
    assert cfg.identification.delays == 0 and cfg.load_n == 0.5
    rec = json.loads(out.read_text().splitlines()[0])
    assert rec["task"] == "fold" and "commit" in rec and "machine" in rec
    assert "| model_only | fold | tip_load | 1 |" in page.read_text()
    assert bc.main(["--quick", "--out", str(out), "--page", str(page)]) == 0
    assert got["cfg"].tasks == ("tip",) and got["cfg"].system == "arm"


def test_the_muscle_profile_flag_reaches_the_plant_and_labels_the_lines(tmp_path, monkeypatch):
    got = {}

    def fake_run_suite(cfg, *, stamp, on_line, log):
        got["cfg"], got["stamp"] = cfg, stamp
        rec = {
            "controller": "kinematic_sensor_noise",
            "task": "C",
            "scenario": "nominal",
            "seed": 0,
        }
        rec.update(worst_rmse_m=0.004, time_to_1cm_s=None, recovery_s=None, qp_failures=0)
        rec.update(ctrl_ms_median=0.5, ctrl_ms_max=2.0, ctrl_ms_p99=1.0, **stamp)
        on_line(rec)
        return [rec]

    monkeypatch.setattr(bc, "run_suite", fake_run_suite)
    monkeypatch.syspath_prepend(str(_root / "benchmarks"))
    out, page = tmp_path / "c.jsonl", tmp_path / "c.md"
    argv = ["--tasks", "C", "--seeds", "0", "--scenarios", "nominal", "--out", str(out)]
    argv += ["--page", str(page), "--muscle-profile", "current"]
    assert bc.main(argv) == 0
    assert got["cfg"].plant_overrides == {"muscle_profile": "current"}
    rec = json.loads(out.read_text().splitlines()[0])
    assert rec["controller"] == "kinematic_sensor_noise@current_profile"
    assert rec["plant_overrides"] == {"muscle_profile": "current"}
    assert "| kinematic_sensor_noise@current_profile | C | nominal |" in page.read_text()
    # the preset's own profile is the suite's plant: no label
    assert bc.plant_overrides("arm", "material") == ({"muscle_profile": "material"}, "")
    assert bc.plant_overrides("arm", None) == ({}, "")
    import pytest

    with pytest.raises(SystemExit, match="muscle-profile"):
        bc.plant_overrides("grid", "current")
