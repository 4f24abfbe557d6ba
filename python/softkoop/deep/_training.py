"""Training of a :class:`~softkoop.deep.DeepKoopman`: minibatch Adam in C++ on the losses of
thesis eqs. 3.6–3.9, with validation monitors, early stopping, checkpoints, staged options
and the step-size schedule (docs/deep_koopman.md, "Training")."""

from __future__ import annotations

import math
import os
from typing import Callable

import numpy as np

from softkoop import _core
from softkoop._validation import positive_float, positive_int
from softkoop.deep._data import shared_half_range, trajectories
from softkoop.deep._network import DTYPES
from softkoop.linear_model import AffineScaler


# A minibatch loss this many times the fit's lowest (floored at 1) is divergence: healthy
# training never multiplies its loss by 10⁴ in scaled coordinates, while a too-large Adam step
# grows it by hundreds of orders of magnitude and can stay finite (FitOptions in trainer.hpp).
DEFAULT_DIVERGENCE_FACTOR = 1e4


def check_divergence_factor(value) -> float:
    """0.0 (off) for None or 0, else a finite factor >= 1."""
    if value is None:
        return 0.0
    f = positive_float(value, "divergence_factor", allow_zero=True)
    if 0.0 < f < 1.0:
        raise ValueError(
            f"divergence_factor: must be >= 1 (or None / 0 to turn the check off), got {value!r}"
        )
    return f


def check_lr_schedule(schedule):
    if schedule not in ("constant", "cosine"):
        raise ValueError(f"lr_schedule: expected 'constant' or 'cosine', got {schedule!r}")
    return schedule


def check_lr_range(config: dict) -> None:
    if config["lr_min"] > config["lr"]:
        raise ValueError(f"lr_min: must be <= lr = {config['lr']}, got {config['lr_min']}")


class Training:
    """Training of a :class:`~softkoop.deep.DeepKoopman`: data windows, the loss and its
    gradient, staged options, :meth:`fit` with its monitors, early stopping, checkpoints and
    the step-size schedule. Mixed into ``DeepKoopman``."""

    # ------------------------------------------------------------------ data
    def _windows(self, Y, U, name: str = "Y"):
        ys, us = trajectories(Y, U, name, "U" if name == "Y" else name + "_U")
        self._require_built()
        if ys[0].shape[1] != self.n_outputs:
            raise ValueError(
                f"{name}: has {ys[0].shape[1]} output channels, the network has {self.n_outputs}"
            )
        if us[0].shape[1] != self.n_inputs:
            raise ValueError(
                f"U: has {us[0].shape[1]} input channels, the network has {self.n_inputs}"
            )
        xs, vs = self._stack(
            [self.y_scaler.transform(y) for y in ys],
            [self.u_scaler.transform(u) if self.n_inputs else u for u in us],
        )
        suffix, _ = DTYPES[self.config["dtype"]]
        return getattr(_core.deep, "Windows" + suffix)(
            np.ascontiguousarray(np.concatenate(xs, axis=0)),
            np.ascontiguousarray(np.concatenate(vs, axis=0)),
            [len(a) for a in vs],
            self._input_width(),
            self.n_inputs,
            self.config["n_steps"],
        )

    # Optimisation settings a built model can change between fit calls without touching its
    # architecture or weights (set_training_options).
    _TRAINING_OPTIONS = (
        "n_steps",
        "lambda1",
        "lambda2",
        "weight_decay",
        "lr",
        "lr_schedule",
        "lr_min",
        "koopman_max_norm",
        "train_linear_block",
        "divergence_factor",
    )

    def set_training_options(self, **options) -> "DeepKoopman":
        """Change optimisation settings and keep everything learned, for staged training.

        Accepts ``n_steps``, ``lambda1``, ``lambda2``, ``weight_decay``, ``lr``,
        ``lr_schedule``, ``lr_min``, ``koopman_max_norm``, ``divergence_factor`` and
        (state-inclusive networks)
        ``train_linear_block``, with the meanings of the constructor. A built network is rebuilt
        with the same parameters, Adam moments and epoch count. The usual use is a horizon
        curriculum: train with a short prediction loss, then refine on whole trajectories::

            model.fit(Y, U, epochs=150)                    # e.g. n_steps = 50
            model.set_training_options(n_steps=U.shape[1] - model.n_delays, lr=1e-5,
                                       lr_schedule="constant")
            model.fit(Y, U, epochs=model.epochs_done + 300, keep_weights=True)

        Why: windows of the whole trajectory are few (one per trajectory), so such an epoch
        is cheap, and the loss is then the long-horizon rollout error itself.
        """
        unknown = sorted(set(options) - set(self._TRAINING_OPTIONS))
        if unknown:
            raise ValueError(
                f"set_training_options: unknown option(s) {unknown}; expected some of "
                f"{list(self._TRAINING_OPTIONS)} (the architecture cannot change)"
            )
        cfg = dict(self.config)
        for key, value in options.items():
            if key == "n_steps":
                cfg[key] = positive_int(value, key)
            elif key in ("lambda1", "lambda2", "weight_decay", "lr_min"):
                cfg[key] = positive_float(value, key, allow_zero=True)
            elif key == "lr":
                cfg[key] = positive_float(value, key)
            elif key == "koopman_max_norm":
                cfg[key] = 0.0 if value is None else positive_float(value, key)
            elif key == "lr_schedule":
                cfg[key] = check_lr_schedule(value)
            elif key == "divergence_factor":
                cfg[key] = check_divergence_factor(value)
            else:  # train_linear_block
                if not self.state_inclusive:
                    raise ValueError("train_linear_block: only for state_inclusive=True networks")
                if not isinstance(value, (bool, np.bool_)):
                    raise TypeError(
                        f"train_linear_block: expected a bool, got {type(value).__name__}"
                    )
                cfg[key] = bool(value)
        check_lr_range(cfg)
        rebuild = self._net is not None and any(
            cfg[k] != self.config.get(k) for k in ("n_steps", "lambda1", "lambda2", "weight_decay")
        )
        self.config = cfg
        if rebuild:  # the C++ network holds the loss settings: a new one with the same state
            old = self._net
            theta, (m, v, step), done = old.get_parameters(), old.get_adam(), old.epochs_done
            self._net = self._new_network()
            self._net.set_parameters(theta)
            self._net.set_adam(m, v, step)
            self._net.epochs_done = done
        return self

    # ------------------------------------------------------------------ training
    def fit(
        self,
        Y,
        U,
        epochs: int,
        batch_size: int = 128,
        *,
        validation=None,
        callback: Callable[[dict], bool | None] | None = None,
        progress: bool = False,
        patience: int | None = None,
        checkpoint: str | os.PathLike | None = None,
        checkpoint_every: int = 1,
        resume: str | os.PathLike | bool | None = None,
        monitor: str = "loss",
        keep_weights: bool = False,
    ) -> "DeepKoopman":
        """Train with minibatch Adam until ``epochs`` epochs are done in total.

        Parameters
        ----------
        Y : (n_traj, T+1, p) array, (T+1, p) array or list of (T_i+1, p) arrays
            Output trajectories (physical units).
        U : (n_traj, T, m) array, (T, m) array or list of (T_i, m) arrays
            Input trajectories; sample k of U acts between Y[k] and Y[k+1]. One row more per
            trajectory (T_i + 1, inputs listed at the output instants) is accepted too, its
            last row unused; the lengths decide (docs/trajectory_data.md).
        epochs : int
            Total number of epochs (a resumed run continues from the checkpoint's count).
        batch_size : int
            Windows per minibatch (thesis 128); windows are shuffled every epoch.
        validation : (Y_val, U_val), optional
            Evaluated after every epoch (``val_loss`` = L1 + λ1 L2 + λ2 L3, no decay term).
        callback : callable(report) -> bool | None, optional
            Called after every epoch with the history entry; return False to stop.
        progress : bool
            Show a tqdm progress bar over epochs.
        patience : int, optional
            Early stopping: stop when ``val_loss`` (or the training loss without validation)
            did not improve for ``patience`` epochs, and restore the best weights.
        checkpoint : path, optional
            Save the full state (weights, Adam moments, epoch, scalers, history) there every
            ``checkpoint_every`` epochs and at the end; the file is replaced atomically.
        resume : path or True, optional
            Load the state from that checkpoint (True: from ``checkpoint``) and continue.
        keep_weights : bool
            Continue from this model's current state (weights, scalers, Adam moments, epoch
            count, history: after ``fit``, :meth:`load` or a checkpoint) instead of
            re-initialising it, e.g. a second training stage after
            :meth:`set_training_options`. ``epochs`` is still the total count. The data must
            have the model's widths; the scalers are not refitted (they define the weights'
            coordinates). A cosine ``lr_schedule`` anneals over this call's epochs.
        monitor : {"loss", "rollout", "rollout_linear"}
            What early stopping and the best-epoch choice look at. "loss" (default): ``val_loss``
            (or the training loss), best weights restored only with ``patience``. "rollout":
            the RMSE of open-loop decoder rollouts over the whole validation trajectories
            (physical units, steps 1..T from the first n_delays + 1 samples; history key
            ``val_rollout_rmse``); "rollout_linear": the same for the linear export
            (state-inclusive networks; ``val_rollout_rmse_linear``). With a rollout monitor
            the weights of the best epoch — the initial (e.g. warm-started) weights count as
            epoch 0 — are always restored at the end (``best_`` says which); ``patience``
            stops after that many epochs without improvement. Needs ``validation``. A
            restore brings back that epoch's Adam moments and step count with its weights;
            ``epochs_done`` and ``history_`` still count every epoch trained.

        Raises
        ------
        ValueError
            Bad data (empty, NaN/inf, inconsistent widths or lengths) or arguments.
        TrainingDiverged
            A non-finite loss or gradient, or a minibatch loss grown beyond
            ``divergence_factor`` times the fit's lowest (constructor); names epoch, batch and
            loss. The model holds the state at the end of the last complete epoch and the
            checkpoint file is left as it was.
        KeyboardInterrupt
            Ctrl-C: training stops within one minibatch, the model keeps the last complete
            epoch (``history_`` is up to date), then the interrupt propagates.
        """
        epochs = positive_int(epochs, "epochs", minimum=0)
        batch_size = positive_int(batch_size, "batch_size")
        checkpoint_every = positive_int(checkpoint_every, "checkpoint_every")
        if patience is not None:
            patience = positive_int(patience, "patience")
        if monitor not in ("loss", "rollout", "rollout_linear"):
            raise ValueError(
                f"monitor: expected 'loss', 'rollout' or 'rollout_linear', got {monitor!r}"
            )
        if monitor != "loss" and validation is None:
            raise ValueError(f"monitor={monitor!r} needs validation=(Y_val, U_val) trajectories")
        if monitor == "rollout_linear" and not self.state_inclusive:
            raise ValueError(
                "monitor='rollout_linear' needs state_inclusive=True (the exact linear export)"
            )
        ys, us = trajectories(Y, U)
        if not isinstance(keep_weights, (bool, np.bool_)):
            raise TypeError(f"keep_weights: expected a bool, got {type(keep_weights).__name__}")
        if keep_weights and resume:
            raise ValueError(
                "keep_weights=True continues from the model in memory, resume= from "
                "a file: give one of them"
            )
        if keep_weights:
            if self._net is None or self.y_scaler is None:
                raise ValueError(
                    "keep_weights=True needs a trained or loaded model (call fit or "
                    "DeepKoopman.load first)"
                )
        elif resume:
            path = checkpoint if resume is True else resume
            if path is None:
                raise ValueError("resume=True needs checkpoint= (the file to resume from)")
            self._load_state(path)
        else:
            self.y_scaler = AffineScaler.fit(np.concatenate(ys, axis=0), "Y")
            if self.shared_output_scale:
                self.y_scaler = shared_half_range(self.y_scaler)
            u_all = np.concatenate(us, axis=0)
            self.u_scaler = (
                AffineScaler.fit(u_all, "U") if u_all.shape[1] else AffineScaler.identity(0)
            )
            self._net = None
            self.history_ = []
            self.C_ = None
            self.state_map_ = None
            if self.config.get("kinematic") is not None:
                from softkoop.deep._kinematic import fit_scalers

                fit_scalers(self.config["kinematic"], self.y_scaler, ys)
            self.build(ys[0].shape[1], us[0].shape[1])
            if self.config.get("warm_start") == "edmd":
                self._warm_start_edmd(ys, us)
        train = self._windows(ys, us)
        val = None
        if validation is not None:
            if not (isinstance(validation, (tuple, list)) and len(validation) == 2):
                raise ValueError("validation: expected a pair (Y_val, U_val)")
            val = self._windows(validation[0], validation[1], name="Y_val")
            val_traj = trajectories(validation[0], validation[1], "Y_val", "Y_val_U")
        net = self._net
        cfg = self.config
        rollout_key = {"rollout": "val_rollout_rmse", "rollout_linear": "val_rollout_rmse_linear"}
        key = rollout_key.get(monitor, "val_loss" if val is not None else "loss")
        restore_best = patience is not None or monitor != "loss"
        # The best epoch's optimiser state is kept with its weights: a restored model is then
        # that epoch's whole state, and a later stage (keep_weights) continues from its Adam
        # moments, not from those of the discarded epochs after it.
        best = {"value": math.inf, "theta": None, "adam": None, "epoch": 0}
        for h in self.history_:
            if h.get(key, math.inf) < best["value"]:
                best.update(value=h[key], epoch=h["epoch"])
        # The initial weights are epoch 0; a continued model's current weights are the
        # baseline the new stage has to beat (they may be an earlier stage's restored best).
        if monitor != "loss" and (keep_weights or not self.history_):
            r0 = self._validation_rollouts(*val_traj)
            best.update(
                value=r0[key],
                epoch=net.epochs_done,
                theta=net.get_parameters(),
                adam=net.get_adam(),
            )
            self.initial_validation_ = r0
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=epochs, initial=net.epochs_done, desc="DeepKoopman", unit="epoch")

        def on_epoch(report: dict) -> bool:
            entry = dict(report)
            if val is not None:
                v = net.evaluate(val)
                entry["val_loss"] = v["loss"] - v["regularization"]
                entry["val_reconstruction"] = v["reconstruction"]
                entry["val_prediction"] = v["prediction"]
                entry["val_metric"] = v["metric"]
                if monitor != "loss":
                    entry.update(self._validation_rollouts(*val_traj))
            self.history_.append(entry)
            keep_going = True
            if entry[key] < best["value"]:
                best.update(value=entry[key], epoch=entry["epoch"])
                if restore_best:
                    best["theta"], best["adam"] = net.get_parameters(), net.get_adam()
            elif patience is not None and entry["epoch"] - best["epoch"] >= patience:
                keep_going = False
            if checkpoint is not None and entry["epoch"] % checkpoint_every == 0:
                self.save(checkpoint)
            if bar is not None:
                bar.update(1)
                bar.set_postfix({k: f"{entry[k]:.3g}" for k in ("loss", "val_loss") if k in entry})
            if callback is not None and callback(entry) is False:
                keep_going = False
            return keep_going

        max_norm = float(cfg.get("koopman_max_norm", 0.0))
        mask = self._gradient_mask()
        growth = float(cfg.get("divergence_factor", DEFAULT_DIVERGENCE_FACTOR))
        try:
            if cfg.get("lr_schedule", "constant") == "constant":
                net.fit(
                    train,
                    epochs,
                    batch_size,
                    cfg["seed"],
                    cfg["lr"],
                    cfg["betas"][0],
                    cfg["betas"][1],
                    cfg["eps"],
                    on_epoch,
                    None,
                    max_norm,
                    mask,
                    divergence_factor=growth,
                )
            else:  # one C++ fit call per epoch, each with its own step size
                stopped = []
                lowest = [math.inf]  # the growth check's reference across the per-epoch calls

                def on_epoch_scheduled(report: dict) -> bool:
                    lowest[0] = min(lowest[0], report["loss"])
                    keep_going = on_epoch(report)
                    if not keep_going:
                        stopped.append(report["epoch"])
                    return keep_going

                # A continued stage (keep_weights) anneals over its own epochs.
                stage0 = net.epochs_done if keep_weights else 0
                for e in range(net.epochs_done + 1, epochs + 1):
                    net.fit(
                        train,
                        e,
                        batch_size,
                        cfg["seed"],
                        self._epoch_lr(e - stage0, epochs - stage0),
                        cfg["betas"][0],
                        cfg["betas"][1],
                        cfg["eps"],
                        on_epoch_scheduled,
                        None,
                        max_norm,
                        mask,
                        divergence_factor=growth,
                        divergence_reference=lowest[0],
                    )
                    if stopped:
                        break
        finally:
            if bar is not None:
                bar.close()
        if restore_best and best["theta"] is not None and best["epoch"] != net.epochs_done:
            net.set_parameters(best["theta"])
            net.set_adam(*best["adam"])
        if monitor != "loss":
            self.best_ = {"epoch": int(best["epoch"]), key: float(best["value"])}
        if not self.state_inclusive:  # a state-inclusive network's export needs no refit
            self._fit_output_map(ys)
            self._fit_state_map(ys, us)
        if checkpoint is not None:
            self.save(checkpoint)
        return self

    def _validation_rollouts(self, ys, us) -> dict:
        """RMSE (physical units) of open-loop rollouts over whole trajectories: steps 1..T from
        the first n_delays + 1 samples; decoder, and the linear export if state-inclusive."""
        d = self.n_delays
        outputs = ["decoder", "linear"] if self.state_inclusive else ["decoder"]
        sq = dict.fromkeys(outputs, 0.0)
        count = 0
        for y, u in zip(ys, us):
            if y.shape[0] <= d + 1:
                continue
            h0 = y[: d + 1] if d else y[0]
            ref = y[d + 1 :]
            for out in outputs:
                pred = self.simulate(h0, u[d:], output=out, u_past=u[:d] if d else None)
                sq[out] += float(np.sum((pred[1:] - ref) ** 2))
            count += ref.size
        if count == 0:
            raise ValueError(f"Y_val: trajectories need more than n_delays + 1 = {d + 1} samples")
        res = {"val_rollout_rmse": math.sqrt(sq["decoder"] / count)}
        if "linear" in sq:
            res["val_rollout_rmse_linear"] = math.sqrt(sq["linear"] / count)
        return res

    def _epoch_lr(self, epoch: int, epochs: int) -> float:
        """Step size of epoch ``epoch`` (1-based) of a fit to ``epochs`` epochs."""
        cfg = self.config
        if cfg.get("lr_schedule", "constant") == "constant" or epochs <= 1:
            return float(cfg["lr"])
        lo, hi = float(cfg.get("lr_min", 0.0)), float(cfg["lr"])
        return lo + (hi - lo) * 0.5 * (1.0 + math.cos(math.pi * (epoch - 1) / epochs))

    def loss_and_grad(self, Y, U) -> tuple[dict, dict]:
        """Loss parts and gradients on (Y, U) taken as one minibatch (all windows).

        Data are scaled with the model's scalers (identity before ``fit``); (Y, U) take the
        layouts of :meth:`fit`. Returns
        (losses, grads): losses has ``loss`` (eq. 3.9), ``reconstruction`` (L1),
        ``prediction`` (L2), ``metric`` (L3), ``regularization`` (R); grads is shaped like
        :meth:`get_weights`. Meant for tests and diagnostics.
        """
        net = self._require_built()
        losses, g = net.loss_and_grad(self._windows(Y, U))
        grads = {}
        for name, rows, cols, off, _ in net.layout:
            block = g[off : off + rows * cols].reshape(cols, rows).T
            grads[name] = np.ascontiguousarray(block[:, 0] if name.endswith(".bias") else block)
        return dict(losses), grads
