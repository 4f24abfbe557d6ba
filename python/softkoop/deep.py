"""Deep Koopman autoencoder with control (shared/design/koopman_mpc.md §3, thesis ch. 3).

The encoder ψ lifts outputs y to a latent z, a linear Koopman layer advances it,
``z+ = K z + B u``, and the decoder ψ⁻¹ maps back to y. Training minimises eq. 3.9,
``L = L1 + λ1 L2 + λ2 L3 + R`` (reconstruction, S-step prediction, metric loss, l2 weight
decay), with minibatch Adam. The network, the losses, their gradients, the optimiser and the
loop are C++ (``softkoop._core.deep``); no PyTorch at run time. This module adds argument
checks, scaling, validation, early stopping, progress bars, checkpoints and the export to a
:class:`~softkoop.linear_model.LinearModel`.

Coordinates: y and u are scaled channel-wise to [-1, 1] (:class:`AffineScaler` fitted on the
training data, koopman_mpc.md §1) and the network works in scaled coordinates; every public
method takes and returns physical units.

Delays: with ``n_delays = d > 0`` the encoder input is the stacked history
``x_k = [y_k, y_{k-1}, …, y_{k-d}]`` (p(d+1) values; the decoder reconstructs all of it and
y_k is its first block). Outputs that are positions only (the arm's tracking points) do not
determine the velocity, so a static ψ(y_k) cannot predict y_{k+1}; one delay supplies it, as
the delay state of EDMD does (koopman_mpc.md §2). ``d = 0`` is the thesis network.

Linear output maps for control (``to_linear_model(output_map=...)``), both fitted on the
training data at the end of ``fit``:

* ``"lstsq"``: the latent state does not contain y, so ``C`` is fitted by least squares from
  encoded training states to scaled outputs, ``C = argmin Σ_k ‖y_k − C ψ(x_k)‖²`` (``C_``);
  K and B are the trained ones. ``simulate(..., output="linear")`` is this model's rollout.
* ``"state"``: a state-inclusive lift ``z = [x_k; u_{k-1}, …, u_{k-d}; 1; ψ(x_k)]`` (the
  delay-d EDMD dictionary of degree 1, koopman_mpc.md §2, augmented with the learned features),
  so ``C = [I_p 0]`` is an exact selection, with ``A, B`` refitted by ridge least squares on the
  training snapshot pairs (EDMD with the encoder as dictionary). ``simulate(..., output="state")``
  is its rollout.

The decoder rollout (``output="decoder"``) stays the predictor for accuracy reports; the
report gives all three so the cost of going linear in y is visible.

State-inclusive network (``state_inclusive=True``, issue 8 accuracy): the network input is
EDMD's delay state ``ζ_k = [y_k, …, y_{k-d}, u_{k-1}, …, u_{k-d}]`` (scaled; koopman_mpc.md §2,
Bruder ordering) and the lifted state carries it exactly, ``z = [ζ; φ(ζ)]`` with φ the encoder
MLP (the thesis encoder, its full width: z has p(d+1) + m d + N entries, e.g. 36 + 10 + 48 for
the arm with one delay; keeping φ at the thesis' 48 / 816 rather than shrinking it to fit the
thesis' total width keeps the thesis encoder unchanged, and with delays ζ alone would nearly
fill 48). The Koopman layer gets a bias, ``z+ = K z + B u + c`` (the constant of EDMD's degree-1
dictionary), and the decoder is the selection of y_k from z plus the decoder MLP r applied to
the φ block, ``ŷ = z[:p] + r(φ)``, r's last layer zero at initialisation (``decoder=None``: no
r). L1, L2, L3 and the weight decay are the thesis losses applied to this network, on the p
outputs. ``to_linear_model()`` is then exact: ``z = [ζ; 1; φ(ζ)]``, A = [K c] (+ the constant's
row), the trained B and ``C = [I_p 0]``; it equals the network's rollout without r.

Warm start (``warm_start="edmd"``, state-inclusive only): before training, the ζ block of
K, c and B is set to the least-squares fit ``ζ_{k+1} ≈ A ζ_k + c + B u_k`` over the training
pairs — the model of ``softkoop.EDMD(delays=d, degree=1)`` on the same data and scaling — and
the φ block is decoupled (K's φ rows and columns, c_φ and B_φ zero). The untrained network
then reproduces EDMD's rollouts exactly, and ``fit(..., monitor="rollout")`` keeps the epoch
(0 = the warm start) with the smallest validation rollout RMSE.

Stability: the thesis trains K unconstrained. With ``koopman_max_norm = r > 0`` every Adam step
is followed by the projection of K onto ``{‖K‖₂ <= r}`` (singular values clipped, done in C++,
trainer.hpp), so ρ(K) <= ‖K‖₂ <= r and long latent rollouts stay bounded; the losses are the
thesis ones. ``lr_schedule="cosine"`` anneals the Adam step size from ``lr`` to ``lr_min`` over
the epochs of a ``fit`` call.

Staged training: :meth:`DeepKoopman.set_training_options` changes the loss and optimiser
settings (``n_steps``, λs, step size, …) of a trained or loaded model and keeps its weights and
Adam state; ``fit(..., keep_weights=True)`` continues from it. A second stage with ``n_steps``
covering whole trajectories makes the loss the long-horizon rollout error itself, at one window
per trajectory (benchmarks/results/deep.md, "Session 9": arm 0.0051 → 0.0042 m over 300 steps).
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from typing import Callable, Sequence

import numpy as np

from softkoop import _core
from softkoop._validation import as_array, positive_float, positive_int
from softkoop.linear_model import AffineScaler, LinearModel

__all__ = ["DeepKoopman", "EncoderLift", "TrainingDiverged"]

TrainingDiverged = _core.deep.TrainingDiverged

_ACTIVATIONS = ("tanh", "elu", "relu", "identity", "linear")
_DTYPES = {"float64": ("64", np.float64), "float32": ("32", np.float32)}
_FORMAT = "softkoop.DeepKoopman/1"


def _widths(x, name: str) -> list[int]:
    if isinstance(x, (str, bytes)) or not isinstance(x, Sequence) or len(x) == 0:
        raise ValueError(f"{name}: expected a non-empty list of layer widths, got {x!r}")
    return [positive_int(w, f"{name}[{i}]") for i, w in enumerate(x)]


def _trajectories(Y, U, name_y: str = "Y", name_u: str = "U"):
    """Normalise trajectory data to lists of (T_i+1, p) and (T_i, m) float64 arrays.

    Accepts one trajectory as 2-D arrays, a batch as 3-D arrays (n_traj, T+1, p) /
    (n_traj, T, m), or lists of 2-D arrays of possibly different lengths.
    """
    if isinstance(Y, (list, tuple)) and len(Y) and np.ndim(Y[0]) == 2:
        ys = [as_array(y, f"{name_y}[{i}]", ndim=2) for i, y in enumerate(Y)]
    else:
        y = as_array(Y, name_y, ndim=(2, 3))
        ys = [y] if y.ndim == 2 else list(y)
    if isinstance(U, (list, tuple)) and len(U) and np.ndim(U[0]) == 2:
        us = [as_array(u, f"{name_u}[{i}]", ndim=2) for i, u in enumerate(U)]
    else:
        u = as_array(U, name_u, ndim=(2, 3))
        us = [u] if u.ndim == 2 else list(u)
    if len(ys) == 0:
        raise ValueError(f"{name_y}: no trajectories given")
    if len(ys) != len(us):
        raise ValueError(f"{name_y}/{name_u}: {len(ys)} output trajectories but {len(us)} input trajectories")
    p, m = ys[0].shape[1], us[0].shape[1]
    if p == 0:
        raise ValueError(f"{name_y}: has zero output channels")
    for i, (y, u) in enumerate(zip(ys, us)):
        if y.shape[1] != p:
            raise ValueError(f"{name_y}[{i}]: has {y.shape[1]} channels, trajectory 0 has {p}")
        if u.shape[1] != m:
            raise ValueError(f"{name_u}[{i}]: has {u.shape[1]} channels, trajectory 0 has {m}")
        if y.shape[0] != u.shape[0] + 1:
            raise ValueError(
                f"{name_y}[{i}]/{name_u}[{i}]: a trajectory needs T+1 outputs for T inputs, "
                f"got {y.shape[0]} outputs and {u.shape[0]} inputs"
            )
    return ys, us


def _atomic_savez(path: str, **arrays) -> None:
    """Write an npz so that an existing file is replaced only by a complete new one."""
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:  # a file object: np.savez would append ".npz" to a name
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


class EncoderLift:
    """Picklable ``lift(y_hist, u_hist) -> z`` for :class:`LinearModel`.

    Holds the architecture and the parameter vector; the C++ network is rebuilt on first use
    (and after unpickling). ``y_hist`` is (n_delays + 1, p) scaled, oldest first; ``u_hist``
    (n_delays, m) scaled, oldest first. ``state_inclusive=False``: z = ψ(x) (u_hist unused);
    True: z = [x; u_{k-1}, …, u_{k-d}; 1; ψ(x)] with x = [y_k, …, y_{k-d}] (newest first), so
    the outputs are the first p entries of z.
    """

    def __init__(self, config: dict, theta: np.ndarray, n_outputs: int, n_inputs: int,
                 state_inclusive: bool = False):
        # A network built with config["state_inclusive"] always gives z = [ζ; 1; φ(ζ)], with
        # ζ = [y_k, …, y_{k-d}, u_{k-1}, …, u_{k-d}] its input (module docstring).
        self.config = dict(config)
        self.theta = np.array(theta, dtype=np.float64)
        self.n_outputs = int(n_outputs)
        self.n_inputs = int(n_inputs)
        self.state_inclusive = bool(state_inclusive)
        self._net = None

    def _network(self):
        if self._net is None:
            d = int(self.config.get("n_delays", 0))
            si = bool(self.config.get("state_inclusive", False))
            p_net = self.n_outputs * (d + 1) + (self.n_inputs * d if si else 0)
            self._net = _make_network(self.config, p_net, self.n_inputs, threads=1,
                                      n_decoded=self.n_outputs if si else 0)
            self._net.set_parameters(self.theta)
        return self._net

    def __call__(self, y_hist, u_hist=None) -> np.ndarray:
        y = as_array(y_hist, "y_hist", ndim=2)
        if y.shape[1] != self.n_outputs:
            raise ValueError(f"y_hist: expected {self.n_outputs} columns, got shape {y.shape}")
        d = int(self.config.get("n_delays", 0))
        if y.shape[0] != d + 1:
            raise ValueError(f"y_hist: expected {d + 1} rows (n_delays + 1), got shape {y.shape}")
        x = np.ascontiguousarray(y[::-1].reshape(1, -1))
        if d and self.n_inputs and (self.state_inclusive or self.config.get("state_inclusive")):
            u = as_array(u_hist, "u_hist", shape=(d, self.n_inputs))
            uh = u[::-1].reshape(-1)
        else:
            uh = np.zeros(0)
        if self.config.get("state_inclusive"):
            zeta = np.concatenate([x[0], uh])
            z = self._network().encode(np.ascontiguousarray(zeta[None]))[0]
            return np.concatenate([z[:zeta.size], [1.0], z[zeta.size:]])
        psi = self._network().encode(x)[0]
        if not self.state_inclusive:
            return psi
        return np.concatenate([x[0], uh, [1.0], psi])

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_net"] = None
        return state

    def __setstate__(self, state):
        state.setdefault("state_inclusive", False)
        self.__dict__.update(state)


def _check_lr_schedule(schedule):
    if schedule not in ("constant", "cosine"):
        raise ValueError(f"lr_schedule: expected 'constant' or 'cosine', got {schedule!r}")
    return schedule


def _check_lr_range(config: dict) -> None:
    if config["lr_min"] > config["lr"]:
        raise ValueError(f"lr_min: must be <= lr = {config['lr']}, got {config['lr_min']}")


def _shared_half_range(scaler: AffineScaler) -> AffineScaler:
    """The same centres, one half-range (the largest) for every non-constant channel."""
    const = np.asarray(scaler.constant, dtype=bool)
    if const.all():
        return scaler
    half = np.where(const, scaler.half_range, scaler.half_range[~const].max())
    return AffineScaler(scaler.centre.copy(), half, const.copy())


def _make_network(config: dict, p: int, m: int, threads: int, n_decoded: int = 0):
    suffix, _ = _DTYPES[config["dtype"]]
    cls = getattr(_core.deep, "Network" + suffix)
    if config.get("state_inclusive", False):
        return cls(p, m, list(config["encoder"]), list(config["decoder"]), config["activation"],
                   config["lambda1"], config["lambda2"], config["weight_decay"],
                   config["n_steps"], config["seed"], threads, True, int(n_decoded))
    return cls(p, m, list(config["encoder"]), list(config["decoder"]), config["activation"],
               config["lambda1"], config["lambda2"], config["weight_decay"], config["n_steps"],
               config["seed"], threads)


class DeepKoopman:
    """Deep Koopman autoencoder with control, trained by a C++ loop.

    Parameters
    ----------
    encoder : list of int
        Widths of the encoder layers after the input; the last is the latent size N
        (thesis arm: [72, 72, 72, 48], i.e. p → 72 → 72 → 72 → 48).
    decoder : list of int
        Widths of the decoder layers before the output; the first must equal ``encoder[-1]``
        (thesis arm: [48, 72, 72, 72], i.e. 48 → 72 → 72 → 72 → p).
    lambda1, lambda2 : float
        Weights of the prediction and metric losses in eq. 3.9 (arm 3, 0.4; grid 5, 0.7).
    weight_decay : float
        l2 weight decay: adds ``weight_decay / 2 · Σ‖W‖²`` over all weight matrices, K and B.
    n_steps : int
        Rollout length S of the multi-step prediction loss L2 (S = 1: the thesis' one-step form).
    n_delays : int
        Past outputs stacked into the encoder input (module docstring); 0 = thesis network.
    activation : {"elu", "tanh", "relu", "identity"}
        Hidden-layer activation (the last encoder and decoder layers are linear).
    lr, betas, eps : Adam hyper-parameters (torch.optim.Adam semantics, bias-corrected).
    dtype : {"float64", "float32"}
        Precision of the network and the training loop.
    threads : int
        Threads used per minibatch; <= 0: all cores. Networks whose widest layer has fewer than
        512 units split each minibatch into contiguous chunks, one per thread (results equal to
        one thread's up to round-off); wider ones (the thesis grid network) split every layer's
        products and the Adam step across the threads instead, with results bitwise equal to
        one thread's.
    seed : int
        Seeds the initial weights and the minibatch shuffling (epoch e uses (seed, e)).
    koopman_max_norm : float, optional
        Stability constraint: project K onto ``‖K‖₂ <= koopman_max_norm`` after every Adam step
        (module docstring). None (default, the thesis): unconstrained.
    lr_schedule : {"constant", "cosine"}
        "cosine": epoch e of a fit to ``epochs`` uses
        ``lr_min + (lr − lr_min)(1 + cos(π (e − 1) / epochs)) / 2`` (resume-consistent).
    lr_min : float
        Final step size of the cosine schedule.
    output_map : {"lstsq", "state"}
        Default output map of :meth:`to_linear_model` (module docstring; "lstsq" as before,
        "state" the state-inclusive lift with an exact selection C). Ignored by a
        state-inclusive network, whose export is exact.
    output_scaling : {"channel", "shared"}
        How outputs are scaled for the network. "channel" (default): each channel's data range
        to [-1, 1]. "shared": per-channel centres and one half-range (the largest) for all
        non-constant channels, so the losses weight every channel's error in physical units
        alike — what a rollout RMSE in metres measures. Per-channel scaling weights a channel by
        1/half-range²: on the arm the tracking point next to the base (half-range 0.012 m)
        counts ~4600× the tip (0.82 m).
    state_inclusive : bool
        Network with ``z = [ζ; φ(ζ)]``, a Koopman bias and the decoder ``ŷ = z[:p] + r(φ)``
        (module docstring); ``decoder`` may then be None (no residual MLP r). False (default):
        the thesis network. ``koopman_max_norm`` would project the whole K, the EDMD block
        included (whose norm is usually > 1), so it is not meant to be combined with it.
    warm_start : {None, "edmd"}
        State-inclusive only: initialise K, B, c from the least-squares EDMD fit of ζ on the
        training data at the start of :meth:`fit` (module docstring).
    fixed_delay_rows : bool
        State-inclusive with delays: the rows of K, B and c that produce the delayed blocks of
        ζ⁺ (y_k, …, y_{k-d+1} and u_k, …, u_{k-d+1}) are the exact shift and are not trained
        (their gradient is masked), as structured EDMD fixes them. Without it Adam moves them
        by ~lr per step, and a shift error is amplified by the finite-difference velocity
        coefficients of the y rows (~1/Ts in scaled units), which wrecks long rollouts.
    train_linear_block : bool
        State-inclusive: also train the ζ → ζ⁺ block of K and the ζ rows of c and B (the EDMD
        part after a warm start). False (default): they stay as initialised and training
        learns φ, its couplings K_ζφ, K_φζ, K_φφ, c_φ, B_φ and the residual r — EDMD plus a
        learned correction. Adam's per-parameter steps (~lr each, whatever the gradient's
        scale) break the cancelling ±1/Ts velocity coefficients of the EDMD rows within one
        epoch (measured: Duffing, lr 1e-4, loss 1e-4 → 0.8), hence the default.
    """

    def __init__(self, encoder=(72, 72, 72, 48), decoder=(48, 72, 72, 72), *, lambda1: float = 3.0,
                 lambda2: float = 0.4, weight_decay: float = 0.0, n_steps: int = 1,
                 n_delays: int = 0, activation: str = "elu", lr: float = 1e-3, betas=(0.9, 0.999), eps: float = 1e-8,
                 dtype: str = "float64", threads: int = 1, seed: int = 0,
                 koopman_max_norm: float | None = None, lr_schedule: str = "constant",
                 lr_min: float = 0.0, output_map: str = "lstsq", state_inclusive: bool = False,
                 warm_start: str | None = None, fixed_delay_rows: bool = True,
                 train_linear_block: bool = False, output_scaling: str = "channel"):
        if not isinstance(state_inclusive, (bool, np.bool_)):
            raise TypeError(f"state_inclusive: expected a bool, got {type(state_inclusive).__name__}")
        if warm_start not in (None, "edmd"):
            raise ValueError(f"warm_start: expected None or 'edmd', got {warm_start!r}")
        if warm_start is not None and not state_inclusive:
            raise ValueError("warm_start='edmd' needs state_inclusive=True (the EDMD state must be "
                             "part of the lifted state)")
        enc = _widths(encoder, "encoder")
        no_residual = state_inclusive and (decoder is None or (
            isinstance(decoder, Sequence) and not isinstance(decoder, (str, bytes)) and len(decoder) == 0))
        dec = [] if no_residual else _widths(decoder, "decoder")
        if dec and enc[-1] != dec[0]:
            raise ValueError(
                f"decoder: input width decoder[0] = {dec[0]} must equal the encoder output "
                f"width encoder[-1] = {enc[-1]}"
            )
        if activation not in _ACTIVATIONS:
            raise ValueError(f"activation: expected one of {_ACTIVATIONS[:4]}, got {activation!r}")
        if dtype not in _DTYPES:
            raise ValueError(f"dtype: expected 'float64' or 'float32', got {dtype!r}")
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise TypeError(f"threads: expected an integer, got {type(threads).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
        _check_lr_schedule(lr_schedule)
        if output_map not in ("lstsq", "state"):
            raise ValueError(f"output_map: expected 'lstsq' or 'state', got {output_map!r}")
        if output_scaling not in ("channel", "shared"):
            raise ValueError(f"output_scaling: expected 'channel' or 'shared', got {output_scaling!r}")
        max_norm = 0.0 if koopman_max_norm is None else positive_float(koopman_max_norm, "koopman_max_norm")
        b1, b2 = (float(b) for b in betas)
        if not (0.0 <= b1 < 1.0 and 0.0 <= b2 < 1.0):
            raise ValueError(f"betas: both must be in [0, 1), got {betas!r}")
        self.config = {
            "encoder": enc, "decoder": dec,
            "lambda1": positive_float(lambda1, "lambda1", allow_zero=True),
            "lambda2": positive_float(lambda2, "lambda2", allow_zero=True),
            "weight_decay": positive_float(weight_decay, "weight_decay", allow_zero=True),
            "n_steps": positive_int(n_steps, "n_steps"),
            "n_delays": positive_int(n_delays, "n_delays", minimum=0),
            "activation": activation, "lr": positive_float(lr, "lr"), "betas": [b1, b2],
            "eps": positive_float(eps, "eps"), "dtype": dtype, "seed": int(seed),
            "koopman_max_norm": max_norm, "lr_schedule": lr_schedule,
            "lr_min": positive_float(lr_min, "lr_min", allow_zero=True), "output_map": output_map,
        }
        if state_inclusive:  # only then, so files and configs of thesis networks are unchanged
            self.config["state_inclusive"] = True
            self.config["warm_start"] = warm_start
            self.config["fixed_delay_rows"] = bool(fixed_delay_rows)
            self.config["train_linear_block"] = bool(train_linear_block)
        if output_scaling != "channel":  # only then, so files of earlier models are unchanged
            self.config["output_scaling"] = output_scaling
        _check_lr_range(self.config)
        self.threads = int(threads)
        self._net = None
        self.y_scaler: AffineScaler | None = None
        self.u_scaler: AffineScaler | None = None
        self.C_: np.ndarray | None = None
        self.state_map_: tuple[np.ndarray, np.ndarray] | None = None
        self.history_: list[dict] = []
        self.best_: dict | None = None
        self.initial_validation_: dict | None = None
        self.warm_start_info_: dict | None = None

    # ------------------------------------------------------------------ construction
    @property
    def is_built(self) -> bool:
        return self._net is not None

    def build(self, n_outputs: int, n_inputs: int) -> "DeepKoopman":
        """Create the network for p = n_outputs, m = n_inputs (``fit`` does this itself)."""
        p = positive_int(n_outputs, "n_outputs")
        m = positive_int(n_inputs, "n_inputs", minimum=0)
        self.n_outputs, self.n_inputs = p, m
        self._net = self._new_network()
        if self._fixed_rows():
            self._set_delay_shift()
        if self.y_scaler is None:
            self.y_scaler = AffineScaler.identity(p)
        if self.u_scaler is None:
            self.u_scaler = AffineScaler.identity(m)
        return self

    def _new_network(self):
        """A C++ network for this model's config and widths (fresh parameters)."""
        return _make_network(self.config, self._input_width(), self.n_inputs, self.threads,
                             n_decoded=self.n_outputs if self.state_inclusive else 0)

    def _require_built(self):
        if self._net is None:
            raise ValueError("the network is not built yet; call fit(Y, U, ...) or build(p, m) first")
        return self._net

    @property
    def n_parameters(self) -> int:
        return int(self._require_built().n_parameters)

    @property
    def n_delays(self) -> int:
        return int(self.config.get("n_delays", 0))

    @property
    def shared_output_scale(self) -> bool:
        return self.config.get("output_scaling", "channel") == "shared"

    @property
    def state_inclusive(self) -> bool:
        return bool(self.config.get("state_inclusive", False))

    def _fixed_rows(self) -> bool:
        return (self.state_inclusive and self.n_delays > 0
                and bool(self.config.get("fixed_delay_rows", True)))

    def _set_delay_shift(self) -> None:
        """Rows p..P of K, B, c = the exact shift ζ⁺[p:] = [y_k, …, y_{k-d+1}, u_k, …, u_{k-d+1}]
        (zero in the φ columns)."""
        p, m, d, P = self.n_outputs, self.n_inputs, self.n_delays, self._input_width()
        w = self.get_weights()
        K, B, c = w["K"], w["B"], w["koopman.bias"]
        K[p:P], B[p:P], c[p:P] = 0.0, 0.0, 0.0
        for j in range(d):  # y block j+1 of ζ⁺ = y block j of ζ
            K[p * (j + 1):p * (j + 2), p * j:p * (j + 1)] = np.eye(p)
        off = p * (d + 1)
        if m:
            B[off:off + m] = np.eye(m)  # u block 0 of ζ⁺ = u_k
            for j in range(d - 1):
                K[off + m * (j + 1):off + m * (j + 2), off + m * j:off + m * (j + 1)] = np.eye(m)
        self.set_weights(w)

    def _gradient_mask(self):
        """0 at the fixed parameters (column-major blocks of θ), else 1: the delay-shift rows
        of K, B, c (``fixed_delay_rows``) and the linear ζ block (``train_linear_block``)."""
        if not self.state_inclusive:
            return None
        freeze_linear = not self.config.get("train_linear_block", False)
        if not (self._fixed_rows() or freeze_linear):
            return None
        p, P = self.n_outputs, self._input_width()
        mask = np.ones(self._net.n_parameters)
        for name, rows, cols, off, _ in self._net.layout:
            if name in ("K", "B", "koopman.bias"):
                block = mask[off:off + rows * cols].reshape(cols, rows)  # (column, row) view
                if self._fixed_rows():
                    block[:, p:P] = 0.0
                if freeze_linear:
                    block[:P if name == "K" else cols, :P] = 0.0
        return mask

    def _input_width(self) -> int:
        """Width of the network input: p(d+1), plus the m·d past inputs of ζ if state-inclusive."""
        d = self.n_delays
        return self.n_outputs * (d + 1) + (self.n_inputs * d if self.state_inclusive else 0)

    def _stack(self, ys_scaled, us_scaled, inputs: bool | None = None):
        """Delay-stack scaled trajectories: x_k = [y_k, …, y_{k-d}] for k = d..T, inputs u_d..;
        with ``inputs`` (default: state-inclusive) x_k = ζ_k also holds u_{k-1}, …, u_{k-d}."""
        d = self.n_delays
        if inputs is None:
            inputs = self.state_inclusive
        if d == 0:
            return ys_scaled, us_scaled
        xs, vs = [], []
        for i, (y, u) in enumerate(zip(ys_scaled, us_scaled)):
            if y.shape[0] <= d:
                raise ValueError(f"Y[{i}]: {y.shape[0]} samples, n_delays = {d} needs more than {d}")
            T1 = y.shape[0] - d
            blocks = [y[d - j:d - j + T1] for j in range(d + 1)]
            if inputs and u.shape[1]:
                T = u.shape[0]
                blocks += [u[d - 1 - j:T - j] for j in range(d)]
            xs.append(np.concatenate(blocks, axis=1))
            vs.append(u[d:])
        return xs, vs

    def _scale_stacked(self, x):
        """Scale rows of stacked physical network inputs (n, width) block by block: d+1 output
        blocks, then (state-inclusive) d input blocks."""
        p, m, d = self.n_outputs, self.n_inputs, self.n_delays
        parts = [self.y_scaler.transform(x[:, j * p:(j + 1) * p]) for j in range(d + 1)]
        if self.state_inclusive and m:
            off = p * (d + 1)
            parts += [self.u_scaler.transform(x[:, off + j * m:off + (j + 1) * m]) for j in range(d)]
        return np.concatenate(parts, axis=1)

    @property
    def latent_dim(self) -> int:
        if self.state_inclusive and self._net is not None:
            return int(self._net.latent)
        return int(self.config["encoder"][-1])

    @property
    def epochs_done(self) -> int:
        return int(self._net.epochs_done) if self._net is not None else 0

    # ------------------------------------------------------------------ data
    def _windows(self, Y, U, name: str = "Y"):
        ys, us = _trajectories(Y, U, name, "U" if name == "Y" else name + "_U")
        self._require_built()
        if ys[0].shape[1] != self.n_outputs:
            raise ValueError(f"{name}: has {ys[0].shape[1]} output channels, the network has {self.n_outputs}")
        if us[0].shape[1] != self.n_inputs:
            raise ValueError(f"U: has {us[0].shape[1]} input channels, the network has {self.n_inputs}")
        xs, vs = self._stack([self.y_scaler.transform(y) for y in ys],
                             [self.u_scaler.transform(u) if self.n_inputs else u for u in us])
        suffix, _ = _DTYPES[self.config["dtype"]]
        return getattr(_core.deep, "Windows" + suffix)(
            np.ascontiguousarray(np.concatenate(xs, axis=0)),
            np.ascontiguousarray(np.concatenate(vs, axis=0)), [len(a) for a in vs],
            self._input_width(), self.n_inputs, self.config["n_steps"])

    # Optimisation settings a built model can change between fit calls without touching its
    # architecture or weights (set_training_options).
    _TRAINING_OPTIONS = ("n_steps", "lambda1", "lambda2", "weight_decay", "lr", "lr_schedule",
                         "lr_min", "koopman_max_norm", "train_linear_block")

    def set_training_options(self, **options) -> "DeepKoopman":
        """Change optimisation settings and keep everything learned, for staged training.

        Accepts ``n_steps``, ``lambda1``, ``lambda2``, ``weight_decay``, ``lr``,
        ``lr_schedule``, ``lr_min``, ``koopman_max_norm`` and (state-inclusive networks)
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
            raise ValueError(f"set_training_options: unknown option(s) {unknown}; expected some of "
                             f"{list(self._TRAINING_OPTIONS)} (the architecture cannot change)")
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
                cfg[key] = _check_lr_schedule(value)
            else:  # train_linear_block
                if not self.state_inclusive:
                    raise ValueError("train_linear_block: only for state_inclusive=True networks")
                if not isinstance(value, (bool, np.bool_)):
                    raise TypeError(f"train_linear_block: expected a bool, got {type(value).__name__}")
                cfg[key] = bool(value)
        _check_lr_range(cfg)
        rebuild = self._net is not None and any(
            cfg[k] != self.config.get(k) for k in ("n_steps", "lambda1", "lambda2", "weight_decay"))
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
    def fit(self, Y, U, epochs: int, batch_size: int = 128, *, validation=None,
            callback: Callable[[dict], bool | None] | None = None, progress: bool = False,
            patience: int | None = None, checkpoint: str | os.PathLike | None = None,
            checkpoint_every: int = 1, resume: str | os.PathLike | bool | None = None,
            monitor: str = "loss", keep_weights: bool = False) -> "DeepKoopman":
        """Train with minibatch Adam until ``epochs`` epochs are done in total.

        Parameters
        ----------
        Y : (n_traj, T+1, p) array, (T+1, p) array or list of (T_i+1, p) arrays
            Output trajectories (physical units).
        U : (n_traj, T, m) array, (T, m) array or list of (T_i, m) arrays
            Input trajectories; sample k of U acts between Y[k] and Y[k+1].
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
            A non-finite loss/gradient; names epoch and batch. The model holds the state at the
            end of the last complete epoch and the checkpoint file is left as it was.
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
            raise ValueError(f"monitor: expected 'loss', 'rollout' or 'rollout_linear', got {monitor!r}")
        if monitor != "loss" and validation is None:
            raise ValueError(f"monitor={monitor!r} needs validation=(Y_val, U_val) trajectories")
        if monitor == "rollout_linear" and not self.state_inclusive:
            raise ValueError("monitor='rollout_linear' needs state_inclusive=True (the exact "
                             "linear export)")
        ys, us = _trajectories(Y, U)
        if not isinstance(keep_weights, (bool, np.bool_)):
            raise TypeError(f"keep_weights: expected a bool, got {type(keep_weights).__name__}")
        if keep_weights and resume:
            raise ValueError("keep_weights=True continues from the model in memory, resume= from "
                             "a file: give one of them")
        if keep_weights:
            if self._net is None or self.y_scaler is None:
                raise ValueError("keep_weights=True needs a trained or loaded model (call fit or "
                                 "DeepKoopman.load first)")
        elif resume:
            path = checkpoint if resume is True else resume
            if path is None:
                raise ValueError("resume=True needs checkpoint= (the file to resume from)")
            self._load_state(path)
        else:
            self.y_scaler = AffineScaler.fit(np.concatenate(ys, axis=0), "Y")
            if self.shared_output_scale:
                self.y_scaler = _shared_half_range(self.y_scaler)
            u_all = np.concatenate(us, axis=0)
            self.u_scaler = AffineScaler.fit(u_all, "U") if u_all.shape[1] else AffineScaler.identity(0)
            self._net = None
            self.history_ = []
            self.C_ = None
            self.state_map_ = None
            self.build(ys[0].shape[1], us[0].shape[1])
            if self.config.get("warm_start") == "edmd":
                self._warm_start_edmd(ys, us)
        train = self._windows(ys, us)
        val = None
        if validation is not None:
            if not (isinstance(validation, (tuple, list)) and len(validation) == 2):
                raise ValueError("validation: expected a pair (Y_val, U_val)")
            val = self._windows(validation[0], validation[1], name="Y_val")
            val_traj = _trajectories(validation[0], validation[1], "Y_val", "Y_val_U")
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
            best.update(value=r0[key], epoch=net.epochs_done, theta=net.get_parameters(), adam=net.get_adam())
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
        try:
            if cfg.get("lr_schedule", "constant") == "constant":
                net.fit(train, epochs, batch_size, cfg["seed"], cfg["lr"], cfg["betas"][0],
                        cfg["betas"][1], cfg["eps"], on_epoch, None, max_norm, mask)
            else:  # one C++ fit call per epoch, each with its own step size
                stopped = []

                def on_epoch_scheduled(report: dict) -> bool:
                    keep_going = on_epoch(report)
                    if not keep_going:
                        stopped.append(report["epoch"])
                    return keep_going

                # A continued stage (keep_weights) anneals over its own epochs.
                stage0 = net.epochs_done if keep_weights else 0
                for e in range(net.epochs_done + 1, epochs + 1):
                    net.fit(train, e, batch_size, cfg["seed"],
                            self._epoch_lr(e - stage0, epochs - stage0),
                            cfg["betas"][0], cfg["betas"][1], cfg["eps"], on_epoch_scheduled,
                            None, max_norm, mask)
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
            h0 = y[:d + 1] if d else y[0]
            ref = y[d + 1:]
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

    def _warm_start_edmd(self, ys, us) -> None:
        """Set the ζ block of K, c, B to ``softkoop.EDMD(delays=d, degree=1)`` fitted on the
        training trajectories (dictionary [ζ; 1], the same scalers: both are fitted on the same
        data), the φ block decoupled (zero rows and columns of K, zero c_φ and B_φ) and the
        residual's last layer zero, so the network's rollouts are EDMD's."""
        import warnings

        from softkoop.edmd import EDMD

        d, P = self.n_delays, self._input_width()
        U_pad = [np.vstack([u, u[-1:]]) for u in us]  # EDMD pairs y_k with u_k: one row more
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # conditioning notes of EDMD are not ours to raise
            edmd = EDMD(delays=d, degree=1).fit(list(ys), U_pad)
        lm = edmd.model_
        # EDMD scales each channel on its own; with output_scaling="shared" the network's
        # half-ranges differ, and ζ_net = R ζ_edmd channel-wise (same centres), so EDMD's model
        # in the network's coordinates is R A R⁻¹, R c, R B: the same rollouts.
        expect = _shared_half_range(edmd.y_scaler_) if self.shared_output_scale else edmd.y_scaler_
        same = (np.array_equal(edmd.y_scaler_.centre, self.y_scaler.centre)
                and np.array_equal(expect.half_range, self.y_scaler.half_range)
                and np.array_equal(edmd.u_scaler_.centre, self.u_scaler.centre)
                and np.array_equal(edmd.u_scaler_.half_range, self.u_scaler.half_range))
        if not same or lm.A.shape != (P + 1, P + 1):
            raise RuntimeError("warm_start='edmd': EDMD's scaling or dictionary [ζ; 1] does not "
                               "match the network input (internal error)")
        R = np.concatenate([np.tile(edmd.y_scaler_.half_range / self.y_scaler.half_range, d + 1),
                            np.ones(self.n_inputs * d)])
        w = self.get_weights()
        K = np.zeros_like(w["K"])
        K[:P, :P] = R[:, None] * lm.A[:P, :P] / R[None, :]
        c = np.zeros_like(w["koopman.bias"])
        c[:P] = R * lm.A[:P, P]
        B = np.zeros_like(w["B"])
        B[:P] = R[:, None] * lm.B[:P]
        w["K"], w["koopman.bias"], w["B"] = K, c, B
        shift_exact = True
        if self._fixed_rows():  # EDMD's structured fit has the exact shift there too: check
            p = self.n_outputs
            fixed = self.get_weights()
            shift_exact = bool(np.array_equal(K[p:P], fixed["K"][p:P])
                               and np.array_equal(B[p:P], fixed["B"][p:P]) and not c[p:P].any())
            K[p:P], B[p:P], c[p:P] = fixed["K"][p:P], fixed["B"][p:P], 0.0
        last = [k for k in w if k.startswith("decoder.") and k.endswith(".weight")]
        if last:
            name = max(last, key=lambda k: int(k.split(".")[1]))
            w[name] = np.zeros_like(w[name])
            w[name[:-len("weight")] + "bias"] = np.zeros_like(w[name[:-len("weight")] + "bias"])
        self.set_weights(w)
        self.warm_start_info_ = {"edmd_fit": dict(edmd.fit_info_), "shift_rows_exact": shift_exact,
                                 "constant_row_exact": bool(np.array_equal(lm.A[P], np.eye(P + 1)[P])
                                                            and not lm.B[P].any())}

    def _epoch_lr(self, epoch: int, epochs: int) -> float:
        """Step size of epoch ``epoch`` (1-based) of a fit to ``epochs`` epochs."""
        cfg = self.config
        if cfg.get("lr_schedule", "constant") == "constant" or epochs <= 1:
            return float(cfg["lr"])
        lo, hi = float(cfg.get("lr_min", 0.0)), float(cfg["lr"])
        return lo + (hi - lo) * 0.5 * (1.0 + math.cos(math.pi * (epoch - 1) / epochs))

    def _fit_output_map(self, ys, max_samples: int = 50000) -> None:
        """Least-squares C from encoded (scaled) training states to scaled outputs."""
        xs, _ = self._stack([self.y_scaler.transform(y) for y in ys], [y[1:] for y in ys])
        x = np.concatenate(xs, axis=0)
        if x.shape[0] > max_samples:  # deterministic, evenly spread subsample
            x = x[np.linspace(0, x.shape[0] - 1, max_samples).astype(np.int64)]
        z = self._net.encode(np.ascontiguousarray(x))
        sol, *_ = np.linalg.lstsq(z, x[:, :self.n_outputs], rcond=None)
        self.C_ = np.ascontiguousarray(sol.T)

    def _state_features(self, y_scaled, u_scaled):
        """State-inclusive lift of one scaled trajectory: rows k = d..T of
        [x_k; u_{k-1}, …, u_{k-d}; 1; ψ(x_k)] (module docstring)."""
        d = self.n_delays
        (x,), _ = self._stack([y_scaled], [u_scaled])
        T = u_scaled.shape[0]
        uh = [u_scaled[d - 1 - j:T - j] for j in range(d)] if self.n_inputs else []
        psi = self._net.encode(np.ascontiguousarray(x))
        return np.concatenate([x, *uh, np.ones((x.shape[0], 1)), psi], axis=1)

    def _fit_state_map(self, ys, us, ridge: float = 1e-8) -> None:
        """Ridge least squares ``[A B] = argmin Σ ‖z_{k+1} − A z_k − B u_k‖²`` over the
        snapshot pairs of the training trajectories in the state-inclusive lift."""
        gram = rhs = None
        for y, u in zip(ys, us):
            ysc = self.y_scaler.transform(y)
            usc = self.u_scaler.transform(u) if self.n_inputs else u
            F = self._state_features(ysc, usc)
            V = np.concatenate([F[:-1], usc[self.n_delays:]], axis=1)
            g, r = V.T @ V, V.T @ F[1:]
            gram, rhs = (g, r) if gram is None else (gram + g, rhs + r)
        n_z = rhs.shape[1]
        lam = ridge * max(np.trace(gram) / gram.shape[0], 1e-300)
        W = np.linalg.solve(gram + lam * np.eye(gram.shape[0]), rhs)
        self.state_map_ = (np.ascontiguousarray(W[:n_z].T), np.ascontiguousarray(W[n_z:].T))

    def koopman_norm(self) -> dict:
        """Spectral norm ‖K‖₂ and spectral radius ρ(K) of the trained Koopman matrix (and ρ of
        the state-inclusive A if fitted): stability diagnostics for long rollouts."""
        K = self.get_weights()["K"]
        out = {"norm": float(np.linalg.norm(K, 2)), "radius": float(np.abs(np.linalg.eigvals(K)).max())}
        if self.state_map_ is not None:
            out["state_radius"] = float(np.abs(np.linalg.eigvals(self.state_map_[0])).max())
        return out

    # ------------------------------------------------------------------ inference
    def encode(self, Y) -> np.ndarray:
        """ψ(x) of physical encoder inputs → latent (n, N) or (N,).

        x is y (n, p) or (p,) without delays, else the stacked history
        [y_k, y_{k-1}, …, y_{k-d}] (n, p(d+1)), newest first; for a state-inclusive network
        ζ = [y_k, …, y_{k-d}, u_{k-1}, …, u_{k-d}] (n, p(d+1) + m d), and z = [ζ scaled; φ].
        """
        net = self._require_built()
        y = as_array(Y, "Y", ndim=(1, 2))
        one = y.ndim == 1
        y2 = np.atleast_2d(y)
        width = self._input_width()
        if y2.shape[1] != width:
            what = "p·(n_delays+1) + m·n_delays" if self.state_inclusive else "p·(n_delays+1)"
            raise ValueError(f"Y: expected {width} columns ({what}), got shape {y.shape}")
        z = net.encode(np.ascontiguousarray(self._scale_stacked(y2)))
        return z[0] if one else z

    def decode(self, Z) -> np.ndarray:
        """ψ⁻¹(z) → physical encoder-input space (y, or the stacked history; y only for a
        state-inclusive network); Z (n, N) or (N,)."""
        net = self._require_built()
        z = as_array(Z, "Z", ndim=(1, 2))
        one = z.ndim == 1
        z2 = np.atleast_2d(z)
        if z2.shape[1] != self.latent_dim:
            raise ValueError(f"Z: expected {self.latent_dim} columns, got shape {z.shape}")
        x = net.decode(np.ascontiguousarray(z2))
        p = self.n_outputs
        y = np.concatenate([self.y_scaler.inverse_transform(x[:, j * p:(j + 1) * p])
                            for j in range(x.shape[1] // p)], axis=1)
        return y[0] if one else y

    def predict(self, Y, U) -> np.ndarray:
        """One-step predictions of y_{k+1} for rows Y (n, p) and U (n, m) → (n, p).

        With delays, Y rows are stacked histories (n, p(d+1)) as in :meth:`encode`
        (state-inclusive: the rows of ζ, (n, p(d+1) + m d)).
        """
        y = as_array(Y, "Y", ndim=2)
        u = as_array(U, "U", ndim=2)
        if y.shape[0] != u.shape[0]:
            raise ValueError(f"Y/U: need the same number of rows, got {y.shape[0]} and {u.shape[0]}")
        d, p = self.n_delays, self.n_outputs
        if self.state_inclusive:
            net = self._require_built()
            z0 = self.encode(y)  # validates the width
            us = self.u_scaler.transform(u) if self.n_inputs else u
            Z = net.rollout_latent(np.atleast_2d(z0), np.ascontiguousarray(us[:, None, :]))
            return self.y_scaler.inverse_transform(net.decode(np.ascontiguousarray(Z[:, 1])))
        if d:
            if y.shape[1] != p * (d + 1):
                raise ValueError(f"Y: expected {p * (d + 1)} columns (p·(n_delays+1)), got shape {y.shape}")
            y = y.reshape(-1, d + 1, p)[:, ::-1]  # oldest first, as simulate takes it
        return self.simulate(y, u[:, None, :])[:, 1, :]

    def simulate(self, y0, U, output: str = "decoder", u_past=None) -> np.ndarray:
        """Roll the model out from y0 under inputs U (physical units).

        Parameters
        ----------
        y0 : (p,) or (n_traj, p); with delays the history (d+1, p) or (n_traj, d+1, p),
            oldest first (the last row is the current output)
        U : (T, m) or (n_traj, T, m), starting at the current sample
        output : {"decoder", "linear", "state"}
            Map latents back through the decoder ψ⁻¹ (the predictor), through the
            least-squares linear map ``C_`` (``to_linear_model("lstsq")``), or roll out the
            state-inclusive refitted model (``to_linear_model("state")``, y = first p of z).
            A state-inclusive network: "decoder" is ŷ = z[:p] + r(φ), "linear" the exact
            linear export ŷ = z[:p] (``to_linear_model()``); "state" does not apply.

        u_past : (n_delays, m) or (n_traj, n_delays, m), optional
            Physical inputs before the current sample, oldest first; ``output="state"`` and
            state-inclusive networks with delays use them (ζ contains u_{k-1}, …, u_{k-d}).

        Returns
        -------
        (T+1, p) or (n_traj, T+1, p) outputs, row 0 being the reconstruction of y0.
        """
        net = self._require_built()
        if output not in ("decoder", "linear", "state"):
            raise ValueError(f"output: expected 'decoder', 'linear' or 'state', got {output!r}")
        if output == "state" and self.state_inclusive:
            raise ValueError("output='state' is the refitted map of a thesis network; a "
                             "state-inclusive network's linear rollout is output='linear'")
        if output == "state" and self.state_map_ is None:
            raise ValueError("output='state' needs the state-inclusive map; call fit first")
        d, p = self.n_delays, self.n_outputs
        y = as_array(y0, "y0", ndim=(1, 2) if d == 0 else (2, 3))
        u = as_array(U, "U", ndim=(2, 3))
        single = y.ndim == (1 if d == 0 else 2)
        if single != (u.ndim == 2):
            want = "(p,)" if d == 0 else "(n_delays+1, p)"
            raise ValueError(f"y0/U: give y0 {want} with U (T, m), or a leading batch axis on both; "
                             f"got {y.shape} and {u.shape}")
        if y.shape[-1] != p or (d and y.shape[-2] != d + 1):
            raise ValueError(f"y0: expected {p} channels and {d + 1} history rows, got shape {y.shape}")
        y3 = (y[None] if single else y).reshape(-1, d + 1, p)
        u3 = u[None] if single else u
        if u3.shape[0] != y3.shape[0] or u3.shape[2] != self.n_inputs:
            raise ValueError(f"U: expected shape ({y3.shape[0]}, T, {self.n_inputs}), got {u.shape}")
        us = np.ascontiguousarray(self.u_scaler.transform(u3)) if self.n_inputs else np.zeros(u3.shape)
        if output == "state":
            ys = self._simulate_state(self.y_scaler.transform(y3), us, u_past)
        elif self.state_inclusive:
            x0 = self._zeta0(self.y_scaler.transform(y3), u_past)
            Z = net.rollout_latent(net.encode(x0), us)
            nb, T1, N = Z.shape
            Z2 = Z.reshape(nb * T1, N)
            ys = net.decode(Z2) if output == "decoder" else Z2[:, :p]
        else:
            x0 = self.y_scaler.transform(y3[:, ::-1]).reshape(y3.shape[0], -1)  # newest first
            z0 = net.encode(np.ascontiguousarray(x0))
            Z = net.rollout_latent(z0, us)
            nb, T1, N = Z.shape
            if output == "decoder":
                ys = net.decode(Z.reshape(nb * T1, N))[:, :p]
            else:
                if self.C_ is None:
                    raise ValueError("output='linear' needs the least-squares map C_; call fit first")
                ys = Z.reshape(nb * T1, N) @ self.C_.T
        out = self.y_scaler.inverse_transform(ys).reshape(u3.shape[0], u3.shape[1] + 1, self.n_outputs)
        return out[0] if single else out

    def _past_inputs(self, u_past, nb):
        """Scaled past inputs (nb, d·m) newest first, from physical (d, m) / (nb, d, m)."""
        d, m = self.n_delays, self.n_inputs
        if u_past is None:
            raise ValueError("u_past: needed with n_delays > 0, the d inputs before the current "
                             "sample (oldest first)")
        up = as_array(u_past, "u_past", ndim=(2, 3))
        up3 = up[None] if up.ndim == 2 else up
        if up3.shape != (nb, d, m):
            raise ValueError(f"u_past: expected shape ({nb}, {d}, {m}) (or ({d}, {m})), got {up.shape}")
        return self.u_scaler.transform(up3)[:, ::-1].reshape(nb, -1)

    def _zeta0(self, y3s, u_past):
        """Scaled network input ζ_0 (nb, width) of a state-inclusive network from scaled
        histories y3s (nb, d+1, p, oldest first) and physical past inputs."""
        nb = y3s.shape[0]
        parts = [y3s[:, ::-1].reshape(nb, -1)]
        if self.n_delays and self.n_inputs:
            parts.append(self._past_inputs(u_past, nb))
        return np.ascontiguousarray(np.concatenate(parts, axis=1))

    def _simulate_state(self, y3s, us, u_past):
        """Rollout of the state-inclusive model from scaled histories y3s (nb, d+1, p, oldest
        first) and scaled inputs us (nb, T, m) → scaled outputs (nb·(T+1), p)."""
        A, B = self.state_map_
        d, p, m = self.n_delays, self.n_outputs, self.n_inputs
        nb, T = us.shape[0], us.shape[1]
        x0 = np.ascontiguousarray(y3s[:, ::-1].reshape(nb, -1))
        parts = [x0]
        if d and m:
            parts.append(self._past_inputs(u_past, nb))
        parts += [np.ones((nb, 1)), self._net.encode(x0)]
        z = np.concatenate(parts, axis=1)
        out = np.empty((nb, T + 1, p))
        out[:, 0] = z[:, :p]
        for t in range(T):
            z = z @ A.T + us[:, t] @ B.T
            out[:, t + 1] = z[:, :p]
        return out.reshape(nb * (T + 1), p)

    def to_linear_model(self, output_map: str | None = None) -> LinearModel:
        """Export a :class:`LinearModel` (scaled coordinates) for control.

        Parameters
        ----------
        output_map : {"lstsq", "state"}, optional
            Default: the constructor's ``output_map``. "lstsq": ``z+ = K z + B u, y = C_ z`` with the trained K, B, the encoder as lift and
            the least-squares output map. "state": the state-inclusive lift
            ``z = [x; u_{k-1..k-d}; 1; ψ(x)]``, A and B refitted by least squares, and
            ``C = [I_p 0]`` an exact selection (module docstring). Both lifts are picklable
            :class:`EncoderLift` objects evaluating on a (n_delays + 1, p) scaled history.
            A state-inclusive network ignores it: its export is exact, ``z = [ζ; 1; φ(ζ)]``,
            ``A = [[K_ζζ, c_ζ, K_ζφ], [0, 1, 0], [K_φζ, c_φ, K_φφ]]``, ``B = [B_ζ; 0; B_φ]``,
            ``C = [I_p 0]`` (its rollout is ``simulate(output="linear")``).
        """
        net = self._require_built()
        if self.state_inclusive:
            return self._exact_linear_model()
        if output_map is None:
            output_map = self.config.get("output_map", "lstsq")
        if output_map not in ("lstsq", "state"):
            raise ValueError(f"output_map: expected 'lstsq' or 'state', got {output_map!r}")
        if self.C_ is None or (output_map == "state" and self.state_map_ is None):
            raise ValueError("to_linear_model needs a trained model with its output map; call fit first")
        info = {"source": "DeepKoopman", "output_map": output_map, "epochs": self.epochs_done,
                "config": dict(self.config)}
        if output_map == "lstsq":
            w = self.get_weights()
            lift = EncoderLift(self.config, net.get_parameters(), self.n_outputs, self.n_inputs)
            return LinearModel(w["K"], w["B"], self.C_, y_scaler=self.y_scaler, u_scaler=self.u_scaler,
                               lift=lift, n_delays=self.n_delays, info=info)
        A, B = self.state_map_
        C = np.zeros((self.n_outputs, A.shape[0]))
        C[:, :self.n_outputs] = np.eye(self.n_outputs)
        lift = EncoderLift(self.config, net.get_parameters(), self.n_outputs, self.n_inputs,
                           state_inclusive=True)
        return LinearModel(A, B, C, y_scaler=self.y_scaler, u_scaler=self.u_scaler, lift=lift,
                           n_delays=self.n_delays, info=info)

    def _exact_linear_model(self) -> LinearModel:
        w = self.get_weights()
        K, B, c = w["K"], w["B"], w["koopman.bias"]
        P, N = self._input_width(), K.shape[0]
        order = np.r_[0:P, N, P:N]  # z_lm = [ζ; 1; φ] from [ζ; φ; 1]
        A_ext = np.zeros((N + 1, N + 1))
        A_ext[:N, :N], A_ext[:N, N], A_ext[N, N] = K, c, 1.0
        A = A_ext[np.ix_(order, order)]
        B_lm = np.vstack([B, np.zeros((1, B.shape[1]))])[order]
        C = np.zeros((self.n_outputs, N + 1))
        C[:, :self.n_outputs] = np.eye(self.n_outputs)
        lift = EncoderLift(self.config, self._net.get_parameters(), self.n_outputs, self.n_inputs)
        info = {"source": "DeepKoopman", "output_map": "exact", "epochs": self.epochs_done,
                "config": dict(self.config)}
        return LinearModel(np.ascontiguousarray(A), np.ascontiguousarray(B_lm), C,
                           y_scaler=self.y_scaler, u_scaler=self.u_scaler, lift=lift,
                           n_delays=self.n_delays, info=info)

    # ------------------------------------------------------------------ weights & state
    def get_weights(self) -> dict[str, np.ndarray]:
        """Named float64 copies: ``encoder.<l>.weight`` (out, in), ``encoder.<l>.bias`` (out,),
        ``K`` (N, N), ``B`` (N, m), ``decoder.<l>.weight``, ``decoder.<l>.bias`` (torch.nn.Linear
        conventions: a layer computes f(W x + b))."""
        net = self._require_built()
        theta = net.get_parameters()
        out = {}
        for name, rows, cols, off, _ in net.layout:
            block = theta[off:off + rows * cols].reshape(cols, rows).T  # column-major in θ
            out[name] = np.ascontiguousarray(block[:, 0] if name.endswith(".bias") else block)
        return out

    def set_weights(self, weights: dict) -> None:
        """Set all weights from a dict shaped like :meth:`get_weights` (all keys required)."""
        net = self._require_built()
        if not isinstance(weights, dict):
            raise TypeError(f"weights: expected a dict of arrays, got {type(weights).__name__}")
        theta = np.empty(net.n_parameters)
        names = set()
        for name, rows, cols, off, _ in net.layout:
            names.add(name)
            if name not in weights:
                raise ValueError(f"weights: missing {name!r}")
            shape = (rows,) if name.endswith(".bias") else (rows, cols)
            a = as_array(weights[name], f"weights[{name!r}]", shape=shape)
            theta[off:off + rows * cols] = a.reshape(rows, cols).T.reshape(-1)
        extra = set(weights) - names
        if extra:
            raise ValueError(f"weights: unknown keys {sorted(extra)}")
        net.set_parameters(theta)

    def loss_and_grad(self, Y, U) -> tuple[dict, dict]:
        """Loss parts and gradients on (Y, U) taken as one minibatch (all windows).

        Data are scaled with the model's scalers (identity before ``fit``). Returns
        (losses, grads): losses has ``loss`` (eq. 3.9), ``reconstruction`` (L1),
        ``prediction`` (L2), ``metric`` (L3), ``regularization`` (R); grads is shaped like
        :meth:`get_weights`. Meant for tests and diagnostics.
        """
        net = self._require_built()
        losses, g = net.loss_and_grad(self._windows(Y, U))
        grads = {}
        for name, rows, cols, off, _ in net.layout:
            block = g[off:off + rows * cols].reshape(cols, rows).T
            grads[name] = np.ascontiguousarray(block[:, 0] if name.endswith(".bias") else block)
        return dict(losses), grads

    def _state(self) -> dict:
        net = self._require_built()
        m, v, step = net.get_adam()
        return {
            "format": np.array(_FORMAT),
            "config": np.array(json.dumps(self.config)),
            "history": np.array(json.dumps(self.history_)),
            "shape": np.array([self.n_outputs, self.n_inputs], dtype=np.int64),
            "theta": net.get_parameters(), "adam_m": m, "adam_v": v,
            "adam_step": np.array(step, dtype=np.int64),
            "epochs_done": np.array(net.epochs_done, dtype=np.int64),
            "y_centre": self.y_scaler.centre, "y_half_range": self.y_scaler.half_range,
            "u_centre": self.u_scaler.centre, "u_half_range": self.u_scaler.half_range,
            "C": self.C_ if self.C_ is not None else np.zeros((0, 0)),
            "state_A": self.state_map_[0] if self.state_map_ is not None else np.zeros((0, 0)),
            "state_B": self.state_map_[1] if self.state_map_ is not None else np.zeros((0, 0)),
        }

    def save(self, path) -> None:
        """Save weights, optimiser state, scalers, output maps and history to an ``.npz`` file."""
        _atomic_savez(os.fspath(path), **self._state())

    def _load_state(self, path) -> None:
        with np.load(os.fspath(path), allow_pickle=False) as f:
            if str(f["format"]) != _FORMAT:
                raise ValueError(f"{path}: not a DeepKoopman file (format {str(f['format'])!r})")
            config = json.loads(str(f["config"]))
            for key in ("encoder", "decoder", "activation", "dtype", "n_steps", "n_delays",
                         "state_inclusive"):
                if key in self.config and config.get(key) != self.config[key]:
                    raise ValueError(
                        f"{path}: checkpoint {key} = {config[key]!r} differs from this model's "
                        f"{self.config[key]!r}")
            if self.config:  # resuming: the optimisation settings of this object win
                config.update({k: v for k, v in self.config.items() if k not in ("seed",)})
            self.config = config
            p, m = (int(x) for x in f["shape"])
            self.y_scaler = AffineScaler(np.array(f["y_centre"]), np.array(f["y_half_range"]))
            self.u_scaler = AffineScaler(np.array(f["u_centre"]), np.array(f["u_half_range"]))
            self._net = None
            self.build(p, m)
            self._net.set_parameters(np.array(f["theta"]))
            self._net.set_adam(np.array(f["adam_m"]), np.array(f["adam_v"]), int(f["adam_step"]))
            self._net.epochs_done = int(f["epochs_done"])
            C = np.array(f["C"])
            self.C_ = C if C.size else None
            self.state_map_ = None
            if "state_A" in f.files and f["state_A"].size:
                self.state_map_ = (np.array(f["state_A"]), np.array(f["state_B"]))
            self.history_ = json.loads(str(f["history"]))

    @classmethod
    def load(cls, path, threads: int = 1) -> "DeepKoopman":
        """Rebuild a model saved with :meth:`save` (or a training checkpoint)."""
        model = cls.__new__(cls)
        model.config = {}
        model.threads = int(threads)
        model._net = None
        model.y_scaler = model.u_scaler = None
        model.C_ = None
        model.state_map_ = None
        model.history_ = []
        model.best_ = model.initial_validation_ = model.warm_start_info_ = None
        model._load_state(path)
        return model

    def __repr__(self) -> str:
        c = self.config
        return (f"DeepKoopman(encoder={c['encoder']}, decoder={c['decoder']}, lambda1={c['lambda1']}, "
                f"lambda2={c['lambda2']}, n_steps={c['n_steps']}, activation={c['activation']!r}, "
                f"dtype={c['dtype']!r}, epochs_done={self.epochs_done})")
