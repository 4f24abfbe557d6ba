"""benchmarks/bench_identification.py: the accuracy figures against hand-computed values."""

import importlib.util
import pathlib
import sys

import numpy as np
import pytest

_root = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(_root / "benchmarks"))  # the benchmark imports its sibling bench_mpc
_spec = importlib.util.spec_from_file_location(
    "bench_identification", _root / "benchmarks" / "bench_identification.py"
)
B = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(B)


def _trajectories(T=80, n_traj=2, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.normal(size=(T + 1, 18)) for _ in range(n_traj)]


def test_figures_of_a_known_error():
    Yte = _trajectories()
    off = 0.01
    pred = [y.copy() for y in Yte]
    pred[0][:, 15] += off  # trajectory 0: the tip (point 5) is off by 1 cm in x throughout
    out = B.physics_floor(Yte, pred)
    assert out["rmse_overall"] == pytest.approx(off * np.sqrt(1 / 18 / 2), rel=1e-12)
    assert out["eq214_mean_max"] == pytest.approx(off / np.sqrt(18), rel=1e-12)
    assert out["eq214_mean_min"] == 0.0
    for H in (10, 25):
        assert out[f"rmse_{H}"] == pytest.approx(off, rel=1e-12)
    assert out["rmse_100"] is None and out["rmse_300"] is None  # 80 samples only


def test_an_exact_model_has_zero_error():
    from softkoop.edmd import EDMD

    rng = np.random.default_rng(1)
    A = 0.9 * np.eye(18) + 0.01 * rng.normal(size=(18, 18))
    Bm = 0.1 * rng.normal(size=(18, 2))
    Ys, Us = [], []
    for _ in range(4):
        U = rng.uniform(-1, 1, (120, 2))
        y = [rng.normal(size=18)]
        for u in U:
            y.append(A @ y[-1] + Bm @ u)
        Ys.append(np.array(y))
        Us.append(U)
    model = EDMD(delays=0).fit(Ys[:3], Us[:3]).model_
    out = B.evaluate(model, Ys[3:], Us[3:])
    assert out["rmse_overall"] < 1e-10 and out["eq214_mean_max"] < 1e-10
    assert out["rmse_100"] < 1e-10 and out["rmse_300"] is None
    assert out["step_us"] > 0
    assert out["horizon_1cm"] is None  # never passes 1 cm


def test_horizon_passing_a_growing_error():
    """One window whose tip error grows by 1 mm per sample: its prefix RMSE passes 1 cm at the
    first H with sqrt(mean_{k<=H} (k mm)^2) > 1 cm, i.e. H = 17."""
    H = 30
    true = np.zeros((H, 18))
    pred = true.copy()
    pred[:, 15] = 1e-3 * np.arange(1, H + 1)
    want = next(
        h for h in range(1, H + 1) if np.sqrt(np.mean((1e-3 * np.arange(1, h + 1)) ** 2)) > 0.01
    )
    assert want == 17
    assert B.horizon_passing([[(pred, true)], []], n_points=6) == want
    assert B.horizon_passing([[(true, true)]], n_points=6) is None
    assert B.horizon_passing([[]], n_points=6) is None


def test_settled_runs_split_on_the_final_motion():
    Y = np.zeros((3, 40, 18))
    Y[1, -1, 17] = 0.05  # the tip moved 5 cm over the last 10 samples: settled (≤ 0.1 m)
    Y[2, -1, 17] = 0.5  # 50 cm: whirling
    settled, motion = B.settled_runs(Y)
    assert settled.tolist() == [True, True, False]
    np.testing.assert_allclose(motion, [0.0, 0.05, 0.5])
