"""Seconds per training epoch of the deep Koopman forms (linear / bilinear latent dynamics,
MLP / kinematic decoder) on the same windows, epochs of the forms interleaved so that machine
load hits them alike; the figure is each form's median epoch time and its ratio to the linear
deep model's.

Data: the thesis_deep set of bench_identification.py (--quick size, cached under --cache), its
first --n-train training trajectories.

Run: PYTHONPATH=python python benchmarks/bench_deep_forms.py [--n-train 40] [--epochs 3]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from _record import commit
from bench_mpc import machine

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cache", default=str(ROOT / "runs/bench_identification"))
    ap.add_argument("--n-train", type=int, default=40)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    from bench_identification import load_dataset
    from softkoop.deep import DeepKoopman
    from softkoop.kinematics import KinematicChains

    data = load_dataset(
        "thesis_deep",
        argparse.Namespace(
            quick=True,
            deep_train=200,
            deep_test=50,
            cache=args.cache,
            threads=2,
            muscle_profile=None,
            floor_only=False,
        ),
    )
    rod_model = data["model"]
    Y, U = list(data["Ytr"][: args.n_train]), list(data["Utr"][: args.n_train])
    chains = KinematicChains.from_rod_model(rod_model, Y)
    common = dict(
        n_delays=1,
        output_scaling="shared",
        n_steps=50,
        lr=3e-4,
        dtype="float32",
        threads=args.threads,
    )
    forms = {
        "deep_linear": dict(state_inclusive=True),
        "deep_bilinear": dict(state_inclusive=True, dynamics="bilinear"),
        "deep_linear_thesis": {},
        "deep_kinematic": dict(kinematics=chains, kinematic_residual=True),
        "deep_bilinear_kinematic": dict(
            kinematics=chains, kinematic_residual=True, dynamics="bilinear"
        ),
    }
    nets = {
        k: DeepKoopman([72, 72, 72, 48], [48, 72, 72, 72], **common, **v) for k, v in forms.items()
    }
    times = {k: [] for k in forms}
    for e in range(1, args.epochs + 1):
        for k, net in nets.items():
            t0 = time.perf_counter()
            net.fit(Y, U, epochs=e, keep_weights=e > 1)
            times[k].append(time.perf_counter() - t0)
    base = float(np.median(times["deep_linear"]))
    meta = {
        "commit": commit(),
        "machine": machine(),
        "n_train": args.n_train,
        "threads": args.threads,
    }
    for k, t in times.items():
        med = float(np.median(t))
        print(
            json.dumps(
                {"model": k, "s_per_epoch": med, "ratio_to_deep_linear": med / base, **meta}
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
