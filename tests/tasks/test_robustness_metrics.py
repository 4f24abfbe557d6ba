"""softkoop.tasks.robustness_metrics: tracking, tip time and recovery of one run."""

import numpy as np

from softkoop.tasks.robustness_metrics import (
    controller_cpu_figures,
    controller_figures,
    run_figures,
)
from softkoop.tasks.robustness_references import TIP_TARGET


def test_tip_time_and_recovery():
    dt, n = 0.01, 400
    ref = np.zeros(6)
    ref[3:] = TIP_TARGET
    Y = np.tile(ref, (n + 1, 1))
    Y[:50, 3] += 0.05  # off by 5 cm for 0.5 s, then on the target
    Y[200:230, 3] += 0.02  # the scenario's step at 2 s knocks it off for 0.3 s
    m = run_figures("tip", Y, ref, dt, 200, 50, "input_bias", tip_target=TIP_TARGET)
    assert abs(m["time_to_1cm_s"] - 2.3) < 1e-9  # "stays within" counts the late excursion
    assert abs(m["recovery_s"] - 0.3) < 1e-9
    assert m["worst_rmse_m"] == 0.0
    nominal = run_figures("tip", Y, ref, dt, 200, 50, "nominal", tip_target=TIP_TARGET)
    assert nominal["recovery_s"] is None


def test_arm_shape_excludes_the_clamped_base_and_uses_5mm():
    dt, n = 0.01, 300
    ref = np.arange(9, dtype=float) * 0.1
    Y = np.tile(ref, (n + 1, 1))
    Y[:, 0] += 1.0  # the base point: not counted
    Y[100:150, 4] += 0.004  # within 5 mm: recovered at once
    Y[150:180, 8] += 0.006  # beyond 5 mm for 0.3 s
    m = run_figures("C", Y, ref, dt, 100, 50, "tip_load")
    assert m["worst_rmse_m"] == 0.0 and m["time_to_1cm_s"] is None
    assert abs(m["recovery_s"] - 0.8) < 1e-9


def test_grid_percent_of_edge_and_recovery_tolerance():
    dt, n, edge = 0.01, 300, 0.25
    ref = np.zeros(3 * 4)
    Y = np.tile(ref, (n + 1, 1))
    Y[:, 1] = 0.002  # one of 4 points 2 mm off in y: RMSE over points 1 mm = 0.4 % of 0.25 m
    Y[200:220, 4] = 0.01  # a 10 mm excursion: RMSE sqrt((4 + 100)/4) mm > 2.5 mm for 0.2 s
    m = run_figures("fold", Y, ref, dt, 200, 50, "tip_load", edge_m=edge)
    assert abs(m["rmse_percent_of_edge"] - 0.4) < 1e-9
    assert abs(m["worst_rmse_m"] - 0.002) < 1e-12
    assert abs(m["recovery_s"] - 0.2) < 1e-9
    Y[-1, 1] = 0.1  # off at the end: never recovered
    assert run_figures("fold", Y, ref, dt, 200, 50, "tip_load", edge_m=edge)["recovery_s"] is None


def test_controller_figures():
    class Ctrl:
        timings = {
            "total": [1e-3, 2e-3, 9e-3],
            "estimator": [1e-4],
            "target": [2e-4],
            "qp": [],
        }
        qp_failures = 2

    f = controller_figures(Ctrl())
    assert abs(f["ctrl_ms_median"] - 2.0) < 1e-9 and abs(f["ctrl_ms_max"] - 9.0) < 1e-9
    assert abs(f["ctrl_ms_first"] - 1.0) < 1e-9 and f["qp_ms_median"] is None
    assert f["qp_failures"] == 2
    assert f["target_reachable"] is None and f["target_residual"] is None

    class Target:
        reachable, residual_m = False, 0.25

    Ctrl.last_target = Target()
    f = controller_figures(Ctrl())
    assert f["target_reachable"] is False and f["target_residual"] == 0.25


def test_controller_cpu_figures():
    f = controller_cpu_figures([1_000_000, 3_000_000, 2_000_000])
    assert abs(f["ctrl_cpu_ms_median"] - 2.0) < 1e-12 and abs(f["ctrl_cpu_ms_max"] - 3.0) < 1e-12
    assert f["ctrl_cpu_max_step"] == 1 and 2.0 < f["ctrl_cpu_ms_p99"] <= 3.0
    assert controller_cpu_figures([])["ctrl_cpu_ms_max"] is None
