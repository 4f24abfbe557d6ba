"""The deep Koopman forms of bench_identification.py: DeepKoopman trained by a fixed-budget
recipe (docs/deep_koopman.md, "Staged training", stage 1 only) behind the estimator interface
the benchmark uses (``fit(Y_list, U_list)`` then ``model_``, a model-protocol model)."""

from __future__ import annotations

import numpy as np


class DeepForm:
    """DeepKoopman with the given latent ``dynamics`` ("linear" | "bilinear").

    Without ``rod_model``: the state-inclusive network with one delay and the EDMD warm start
    (so epoch 0 is EDMD). With it: the thesis network with one delay and the kinematic
    decoder of the rod's tracking-point chains plus a residual. Both: shared output scaling,
    S = 50, float32, lr 3e-4 on a cosine schedule to 1e-6 over ``epochs`` epochs, the best
    epoch by the rollout RMSE of the last ``n_val`` training trajectories (held out from the
    gradient steps). ``info_`` records the seconds per epoch.
    """

    def __init__(
        self, dynamics: str, epochs: int, n_val: int = 20, threads: int = 2, rod_model=None
    ):
        self.dynamics, self.epochs, self.n_val, self.threads = dynamics, epochs, n_val, threads
        self.rod_model = rod_model

    def fit(self, Y, U):
        from softkoop.deep import DeepKoopman
        from softkoop.kinematics import KinematicChains

        n = len(Y) - self.n_val
        if self.rod_model is None:
            form = dict(state_inclusive=True, warm_start="edmd")
        else:
            chains = KinematicChains.from_rod_model(self.rod_model, Y[:n])
            form = dict(kinematics=chains, kinematic_residual=True)
        net = DeepKoopman(
            [72, 72, 72, 48],
            [48, 72, 72, 72],
            n_delays=1,
            **form,
            output_scaling="shared",
            n_steps=50,
            lr=3e-4,
            lr_schedule="cosine",
            lr_min=1e-6,
            dtype="float32",
            threads=self.threads,
            dynamics=self.dynamics,
        )
        net.fit(
            Y[:n],
            U[:n],
            epochs=self.epochs,
            batch_size=128,
            validation=(Y[n:], U[n:]),
            monitor="rollout",
        )
        secs = [h["seconds"] for h in net.history_]
        self.info_ = {
            "epochs": self.epochs,
            "best_epoch": int(net.best_["epoch"]) if net.best_ else None,
            "s_per_epoch_median": float(np.median(secs)) if secs else None,
            "n_parameters": net.n_parameters,
        }
        self.net_ = net
        self.model_ = net.to_model()
        return self


def deep_forms(rod_model, epochs: int, threads: int) -> dict:
    """The benchmark's constructors of the deep forms, by model name."""
    return {
        "deep_linear": lambda: DeepForm("linear", epochs, threads=threads),
        "deep_bilinear": lambda: DeepForm("bilinear", epochs, threads=threads),
        "deep_kinematic": lambda: DeepForm("linear", epochs, threads=threads, rod_model=rod_model),
        "deep_bilinear_kinematic": lambda: DeepForm(
            "bilinear", epochs, threads=threads, rod_model=rod_model
        ),
    }


__all__ = ["DeepForm", "deep_forms"]
