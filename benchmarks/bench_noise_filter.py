"""Time per filter update when the measurement noise V changes: the DARE re-solve against the
Riccati recursion (softkoop.estimation.KalmanFilter.set_measurement_noise).

The filter is the model-only controller's (softkoop.model_only.model_only_controller on the
arm's task-agnostic data of seed 0, the C reference); V is raised by the encoded 1 mm position
noise. Prints one JSON line: the DARE solve [ms], the steady-state update [ms] and the
recursion's update [ms] (median and max over its steps), the steps and the gain's distance to
the DARE gain when the recursion ends.

    PYTHONPATH=python python3 benchmarks/bench_noise_filter.py [--record]
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import numpy as np

import _record


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args(argv)
    if args.record:
        _record.tee_json_lines(__file__)
    from softkoop.model_only import model_only_controller
    from softkoop.tasks.robustness import plant_model
    from softkoop.tasks.robustness_models import IdentificationSettings, identification_data
    from softkoop.tasks.robustness_references import arm_references

    model = plant_model("arm")
    data = identification_data(model, 0, IdentificationSettings.for_system("arm"), 2)
    ref = arm_references(model, ("C",), 0, 2).reference["C"]
    ctrl = model_only_controller(model, *data, reference=ref, integral_gain=0.01, noise_window=100)
    kf = ctrl.inner.estimator
    sigma = np.where(np.ptp(np.concatenate(data[0]), axis=0) > 1e-9, 1e-3, 0.0)
    V = kf.V + ctrl.encoded_noise_covariance(ctrl.chains.encode(ref), sigma)
    dare = copy.deepcopy(kf)
    t0 = time.perf_counter()
    dare.set_measurement_noise(V, resolve="dare")
    dare_ms = (time.perf_counter() - t0) * 1e3
    q, u = ctrl.chains.encode(ref), np.zeros(kf.n_inputs)
    d = int(ctrl.model.inner.n_delays)
    kf.reset_from_history(np.repeat(q[None], d + 1, axis=0), np.zeros((d, kf.n_inputs)))
    steady = []
    for _ in range(50):
        t0 = time.perf_counter()
        kf.update(q, u)
        steady.append(time.perf_counter() - t0)
    kf.set_measurement_noise(V)
    rec = []
    while kf.converging:
        t0 = time.perf_counter()
        kf.update(q, u)
        rec.append(time.perf_counter() - t0)
    gain_err = np.linalg.norm(kf.gain - dare.gain) / np.linalg.norm(dare.gain)
    print(
        json.dumps(
            {
                "n": int(kf.A_a.shape[0]),
                "dare_ms": dare_ms,
                "steady_update_ms_median": float(np.median(steady) * 1e3),
                "recursion_update_ms_median": float(np.median(rec) * 1e3),
                "recursion_update_ms_max": float(np.max(rec) * 1e3),
                "recursion_steps": len(rec),
                "riccati_rtol": kf.riccati_rtol,
                "gain_rel_err": float(gain_err),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
