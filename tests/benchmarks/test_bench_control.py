"""benchmarks/bench_control.py: metrics, the loaded-plant switch and the results page."""

import importlib.util
import json
import pathlib

import numpy as np

_root = pathlib.Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "bench_control", _root / "benchmarks" / "bench_control.py"
)
bc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bc)


def test_metrics_recovery_and_tip_time():
    dt, n = 0.01, 400
    ref = np.zeros(6)
    ref[3:] = bc.TIP_TARGET
    Y = np.tile(ref, (n + 1, 1))
    Y[:50, 3] += 0.05  # off by 5 cm for 0.5 s, then on the target
    Y[200:230, 3] += 0.02  # the scenario's step at 2 s knocks it off for 0.3 s
    m = bc.metrics("tip", Y, ref, dt, 200, 50, "input_bias")
    assert abs(m["time_to_1cm_s"] - 2.3) < 1e-9  # "stays within" counts the late excursion
    assert abs(m["recovery_s"] - 0.3) < 1e-9
    assert m["worst_rmse_m"] == 0.0
    assert bc.metrics("tip", Y, ref, dt, 200, 50, "nominal")["recovery_s"] is None


def test_switch_to_loaded_keeps_the_state():
    plant = bc.plant_model()
    a, b = plant.simulator(), plant.simulator()
    u = np.full(plant.n_inputs, 0.05)
    for _ in range(30):
        a.step_sample(u)
        b.step_sample(u)
    bc.switch_to_loaded(b, plant, np.zeros(3))  # zero force: the same motion
    for _ in range(30):
        ya, yb = a.step_sample(u), b.step_sample(u)
    assert np.abs(ya - yb).max() < 1e-4 and abs(a.t - b.t) < 1e-12
    bc.switch_to_loaded(b, plant, np.array([-2.0, 0.0, 0.0]))
    for _ in range(30):
        ya, yb = a.step_sample(u), b.step_sample(u)
    assert yb[-3] < ya[-3] - 1e-3  # the load pushes the tip along −x


def test_page_groups_seeds(tmp_path):
    rec = {
        "controller": "model_only",
        "task": "C",
        "scenario": "input_bias",
        "time_to_1cm_s": None,
        "ctrl_ms_median": 0.5,
        "ctrl_ms_max": 3.0,
        "ctrl_ms_p99": 1.0,
        "qp_failures": 1,
    }
    lines = [
        dict(rec, seed=0, worst_rmse_m=0.002, recovery_s=0.4),
        dict(rec, seed=1, worst_rmse_m=0.004, recovery_s=None),
    ]
    page = tmp_path / "control.md"
    page.write_text("# head\n\nkept text\n")
    bc.write_page(lines, page)
    text = page.read_text()
    assert text.startswith("# head\n\nkept text\n<!-- table -->")
    assert "| model_only | C | input_bias | 2 | 3 / 4 | — | 0.4 / never | 0.5 / 1 / 3 | 2 |" in text
    json.dumps(lines)
