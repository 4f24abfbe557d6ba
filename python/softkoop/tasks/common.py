"""The run machinery every job shares: run context and stages, identification, validation, timing.

A job (:mod:`softkoop.tasks.arm`, :mod:`softkoop.tasks.grid`) gets a :class:`RunContext` holding
the resolved config, the run directory and what the run collects (metrics, arrays, figures); its
methods are the stages every job starts with (dataset, steady-state solver, identification and
open-loop validation) and the end (:meth:`RunContext.finish`: metrics.json, arrays, report).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CountingController",
    "RunContext",
    "RunResult",
    "Stages",
    "time_models",
    "validation_errors",
]


def validation_errors(lm, Y, U, *, length: float = 1.0) -> dict:
    """Open-loop validation of an identified model ``lm`` (any form of the model protocol,
    :mod:`softkoop.model_protocol`: LinearModel, BilinearModel, KinematicModel) on physical
    trajectories Y (B, T + 1, p) [m] under U (B, T, m).

    Each trajectory is rolled out from the lift of its first ``n_delays + 1`` samples under
    its inputs. Returns eq. 2.14's Error_mean(t) per trajectory (T', ) stacked (B, T'),
    its time mean per trajectory (``mean_error``), the per-point RMSE (n_points, 3) over
    everything, and the rollouts themselves (physical, aligned with ``Y[:, d:]``).
    """
    Y = np.asarray(Y, dtype=np.float64)
    U = np.asarray(U, dtype=np.float64)
    from softkoop.model_protocol import check_model

    check_model(lm, need=("n_delays", "y_scaler", "u_scaler", "lift", "simulate"), name="lm")
    d = int(lm.n_delays)
    preds = []
    for y, u in zip(Y, U):
        z0 = lm.lift(y[: d + 1], u[:d])
        ys = lm.simulate(z0, lm.u_scaler.transform(u[d:]))
        preds.append(lm.y_scaler.inverse_transform(ys))
    P = np.stack(preds)  # (B, T+1-d, p)
    err = P - Y[:, d:]
    e_mean = np.sqrt(np.mean(err**2, axis=2)) / length  # eq. 2.14, L = rod length
    rmse = np.sqrt(np.mean(err.reshape(err.shape[0], err.shape[1], -1, 3) ** 2, axis=(0, 1)))
    return {
        "error_mean_t": e_mean,
        "mean_error": e_mean.mean(axis=1),
        "rmse_m": rmse,
        "prediction": P,
        "max_abs_error_m": float(np.abs(err).max()),
    }


def time_models(model, lm, steps, repeats: int = 5) -> dict:
    """Wall time of ``steps`` samples on the physics model vs the LinearModel (Table 2.3).

    Both advance the same number of 0.01 s samples from rest under random inputs; medians of
    ``repeats``. A Koopman rollout of a few samples takes microseconds, below what one clock
    read resolves reliably, so each of its repeats times a loop of calls lasting >= 2 ms and
    reports the time per call.
    """
    rng = np.random.default_rng(0)
    ph, ko = [], []
    m = int(lm.n_inputs)
    for n in steps:
        U = rng.uniform(-1, 1, (int(n), m))
        Us = lm.u_scaler.transform(U)
        z0 = np.zeros(lm.n_state)
        tic = time.perf_counter()
        lm.simulate(z0, Us)
        loops = int(min(10_000, max(1, 2e-3 // max(time.perf_counter() - tic, 1e-9))))
        tp, tk = [], []
        for _ in range(repeats):
            tic = time.perf_counter()
            model.simulate(U)
            tp.append(time.perf_counter() - tic)
            tic = time.perf_counter()
            for _ in range(loops):
                lm.simulate(z0, Us)
            tk.append((time.perf_counter() - tic) / loops)
        ph.append(float(np.median(tp)))
        ko.append(float(np.median(tk)))
    return {
        "steps": [int(s) for s in steps],
        "physics_s": ph,
        "koopman_s": ko,
        "speedup": [p / k for p, k in zip(ph, ko)],
    }


class CountingController:
    """Wraps a DenseMPC: on an unsolved QP apply the clipped unconstrained optimum and count it,
    so a run finishes and the report states how often that happened.

    Parameters
    ----------
    mpc : softkoop.DenseMPC
        The controller; ``control`` is called with ``fallback="clip"``.

    Attributes
    ----------
    unsolved : int
        Steps whose QP was not solved.
    iterations : list of int
        Solver iterations per step.
    """

    def __init__(self, mpc):
        self.mpc = mpc
        self.model = mpc.model
        self.n_inputs = mpc.model.n_inputs
        self.unsolved = 0
        self.iterations: list[int] = []

    def control(self, y_history, u_history, reference):
        u = self.mpc.control(y_history, u_history, reference, fallback="clip")
        sol = self.mpc.last_solution
        if sol is not None:
            self.unsolved += int(not sol.solved)
            self.iterations.append(int(sol.iterations))
        return u


@dataclass
class RunResult:
    """What :func:`softkoop.tasks.run` produced: the run directory and the metrics written to metrics.json."""

    path: Path
    metrics: dict


class Stages:
    """Wall time per stage (``timed``) and tqdm progress bars on stderr (``bar``)."""

    def __init__(self, progress: bool):
        self.progress = progress
        self.times: dict[str, float] = {}

    def bar(self, total, desc, unit="it"):
        from tqdm.auto import tqdm

        return tqdm(
            total=total,
            desc=desc,
            unit=unit,
            disable=not self.progress,
            file=sys.stderr,
            leave=False,
        )

    def timed(self, name):
        stages = self

        class _T:
            def __enter__(self):
                self.t = time.perf_counter()
                if stages.progress:
                    print(f"softkoop run: {name} ...", file=sys.stderr)

            def __exit__(self, *exc):
                stages.times[name] = stages.times.get(name, 0.0) + time.perf_counter() - self.t

        return _T()


class RunContext:
    """State shared by the stages of one run: config, directory, figures, arrays, metrics,
    and the stages every job starts with (dataset, steady states, identification).

    Parameters
    ----------
    cfg : dict
        The resolved job config.
    directory : path
        An existing directory the run writes into.
    progress : bool
        Progress bars and stage messages on stderr.
    """

    def __init__(self, cfg: dict, directory, progress: bool):
        self.t_start = time.perf_counter()
        self.cfg = cfg
        self.dir = Path(
            directory
        )  # where this run writes (softkoop.tasks.run publishes it when done)
        (self.dir / "config.json").write_text(json.dumps(cfg, indent=2, sort_keys=True) + "\n")
        self.fig_dir = self.dir / "figures"
        self.formats = tuple(cfg["figures"]["formats"])
        self.st = Stages(progress)
        self.progress = progress
        self.threads = cfg["run"]["threads"]
        self.controlled_model = None  # the headline controller's model (the suite stage sets it)
        self.suite_path_builds = None  # a path headline's rounds in flight (suite_stage)
        self.metrics: dict = {
            "config_name": cfg["run"]["name"],
            "job": cfg["run"]["job"],
            "models": list(cfg["run"]["models"]),
        }
        self.arrays: dict[str, np.ndarray] = {}
        self.figures: dict[str, str] = {}

    def save(self, fig, name: str) -> None:
        from softkoop.tasks import plots

        paths = plots.save_figure(fig, self.fig_dir, name, self.formats)
        self.figures[name] = str(paths[0].relative_to(self.dir))

    def dataset(self):
        """Generate the dataset into the run directory; returns (model, train, validation)."""
        from softkoop import data as skdata
        from softkoop.data.systems import build_model

        cfg = self.cfg
        with self.st.timed("dataset"):
            gen = skdata.generate(
                cfg["data"], self.dir / "dataset", threads=self.threads, progress=self.progress
            )
            ds = skdata.open_dataset(gen.path)
            train, val = ds.train, ds.validation
            model = build_model(cfg["data"]["system"])
        self.metrics["dataset"] = {
            "n_train": len(train),
            "n_validation": len(val),
            "n_steps": int(ds.n_steps),
            "sample_dt_s": float(ds.sample_dt),
            "wall_s": gen.wall_s,
        }
        return model, train, (val if len(val) else train)

    def dataset_and_steady_state(self):
        """The dataset plus a steady-state solver on its physics model (for shooting)."""
        from softkoop import shapes

        model, train, val = self.dataset()
        rc = self.cfg["references"]
        steady = shapes.rod_steady_state(
            model,
            damping_constant=rc["damping_constant"],
            settle_s=rc["settle_s"],
            threads=self.threads,
        )
        return model, train, val, steady

    def identify(self, train, val, length: float) -> dict:
        """Fit every configured model; validate each by open-loop rollouts; returns LinearModels."""
        from softkoop.tasks import plots

        cfg = self.cfg
        lms: dict[str, Any] = {}
        if "edmd" in cfg["run"]["models"]:
            with self.st.timed("edmd"):
                from softkoop.edmd import EDMD

                # EDMD pairs Y[k] with the input applied at the same instant, so U gets as many
                # rows as Y; the padded last row (a repeat, inside the data range) is never used.
                U_pad = [np.vstack([u, u[-1:]]) for u in train.u]
                est = EDMD(**cfg["edmd"]).fit(list(train.y), U_pad)
                lms["edmd"] = est.model_
        if "deep" in cfg["run"]["models"]:
            with self.st.timed("deep"):
                from softkoop.deep import DeepKoopman

                d = cfg["deep"]
                net = DeepKoopman(
                    d["encoder"],
                    d["decoder"],
                    threads=self.threads,
                    seed=cfg["run"]["seed"],
                    **d["options"],
                )
                net.fit(
                    train.y,
                    train.u,
                    d["epochs"],
                    d["batch_size"],
                    validation=(val.y, val.u),
                    progress=self.progress,
                )
                stage2 = dict(d["stage2"])
                if stage2:  # a horizon curriculum: then whole trajectories (docs/deep_koopman.md)
                    epochs2, batch2 = (
                        stage2.pop("epochs"),
                        stage2.pop("batch_size", d["batch_size"]),
                    )
                    n_min = min(len(u) for u in train.u)
                    stage2["n_steps"] = stage2.get("n_steps", n_min - net.n_delays)
                    net.set_training_options(**stage2)
                    net.fit(
                        train.y,
                        train.u,
                        net.epochs_done + epochs2,
                        batch2,
                        validation=(val.y, val.u),
                        progress=self.progress,
                        keep_weights=True,
                    )
                lms["deep"] = net.to_linear_model()
                last = net.history_[-1] if net.history_ else {}
                self.metrics.setdefault("deep", {})["training"] = {
                    "epochs": net.epochs_done,
                    "final_loss": last.get("loss"),
                    "final_val_loss": last.get("val_loss"),
                    "stage2_n_steps": stage2.get("n_steps"),
                }
        with self.st.timed("validation"):
            val_err = {}
            for name, lm in lms.items():
                v = validation_errors(lm, val.y, val.u, length=length)
                val_err[name] = v
                self.metrics.setdefault(name, {})["identification"] = {
                    "n_state": lm.n_state,
                    "n_delays": lm.n_delays,
                    "validation_mean_error_max": float(v["mean_error"].max()),
                    "validation_mean_error_min": float(v["mean_error"].min()),
                    "validation_worst_rmse_m": float(v["rmse_m"].max()),
                    "validation_max_abs_error_m": v["max_abs_error_m"],
                }
            t_val = np.asarray(val.t)
            for name, v in val_err.items():
                i_max, i_min = int(np.argmax(v["mean_error"])), int(np.argmin(v["mean_error"]))
                tt = t_val[lms[name].n_delays :]
                self.save(
                    plots.plot_prediction_error(
                        tt,
                        {
                            "max mean error": v["error_mean_t"][i_max],
                            "min mean error": v["error_mean_t"][i_min],
                        },
                        title=f"{name}: validation prediction error (eq. 2.14)",
                    ),
                    f"prediction_error_{name}",
                )
            d0 = max(lm.n_delays for lm in lms.values())
            preds = {n: v["prediction"][0][d0 - lms[n].n_delays :] for n, v in val_err.items()}
            self.save(
                plots.plot_prediction_traces(t_val[d0:], val.y[0][d0:], preds), "prediction_traces"
            )
        return lms

    def finish(self, title: str) -> RunResult:
        from softkoop.tasks import report

        self.metrics["stage_s"] = dict(self.st.times)
        self.metrics["wall_s"] = time.perf_counter() - self.t_start
        np.savez_compressed(self.dir / "arrays.npz", **self.arrays)
        report.write_metrics(self.dir / "metrics.json", self.metrics)
        clean = report.to_jsonable(self.metrics)
        (self.dir / "report.md").write_text(
            report.render_report(clean, figures=self.figures, title=title)
        )
        return RunResult(path=self.dir, metrics=clean)
