"""The deep Koopman autoencoder with control: construction, weights, encode/decode, one-step
prediction and rollouts (docs/deep_koopman.md; thesis ch. 3)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int
from softkoop.deep._export import LinearExport
from softkoop.deep._io import Persistence
from softkoop.deep._network import ACTIVATIONS, DTYPES, DYNAMICS, layer_widths, make_network
from softkoop.deep._training import (
    DEFAULT_DIVERGENCE_FACTOR,
    Training,
    check_divergence_factor,
    check_lr_range,
    check_lr_schedule,
)
from softkoop.deep._widen import Widening
from softkoop.linear_model import AffineScaler


class DeepKoopman(Training, LinearExport, Widening, Persistence):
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
        Past outputs stacked into the encoder input (``softkoop.deep`` docstring); 0 = thesis network.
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
        (``softkoop.deep`` docstring). None (default, the thesis): unconstrained.
    lr_schedule : {"constant", "cosine"}
        "cosine": epoch e of a fit to ``epochs`` uses
        ``lr_min + (lr − lr_min)(1 + cos(π (e − 1) / epochs)) / 2`` (resume-consistent).
    lr_min : float
        Final step size of the cosine schedule.
    output_map : {"lstsq", "state"}
        Default output map of :meth:`to_linear_model` (``softkoop.deep`` docstring): "lstsq"
        the trained K, B with a least-squares C, "state" the state-inclusive lift with an exact
        selection C. Ignored by a
        state-inclusive network, whose export is exact.
    output_scaling : {"channel", "shared"}
        How outputs are scaled for the network. "channel" (default): each channel's data range
        to [-1, 1]. "shared": per-channel centres and one half-range (the largest) for all
        non-constant channels, so the losses weight every channel's error in physical units
        alike — what a rollout RMSE in metres measures. Per-channel scaling weights a channel by
        1/half-range², so a channel with a small range (the arm's tracking point next to the
        base) dominates one with a large range (the tip).
    state_inclusive : bool
        Network with ``z = [ζ; φ(ζ)]``, a Koopman bias and the decoder ``ŷ = z[:p] + r(φ)``
        (``softkoop.deep`` docstring); ``decoder`` may then be None (no residual MLP r).
        False (default): the thesis network. ``koopman_max_norm`` would project the whole K, the EDMD block
        included (whose norm is usually > 1), so it is not meant to be combined with it.
    warm_start : {None, "edmd"}
        State-inclusive only: initialise K, B, c from the least-squares EDMD fit of ζ on the
        training data at the start of :meth:`fit` (``softkoop.deep`` docstring).
    fixed_delay_rows : bool
        State-inclusive with delays: the rows of K, B and c that produce the delayed blocks of
        ζ⁺ (y_k, …, y_{k-d+1} and u_k, …, u_{k-d+1}) are the exact shift and are not trained
        (their gradient is masked), as structured EDMD fixes them. Without it Adam moves them
        by ~lr per step, and a shift error is amplified by the finite-difference velocity
        coefficients of the y rows (~1/Ts in scaled units), which wrecks long rollouts.
    train_linear_block : bool
        State-inclusive: also train the ζ → ζ⁺ block of K and the ζ rows of c and B (the EDMD
        part after a warm start). False (default): they stay as initialised and training
        learns φ, its couplings K_ζφ, K_φζ, K_φφ, c_φ, B_φ (and the φ rows of a bilinear H)
        and the residual r — EDMD plus a learned correction. Adam's per-parameter steps (~lr each, whatever the gradient's
        scale) break the cancelling ±1/Ts velocity coefficients of the EDMD rows within one
        epoch, hence the default.
    divergence_factor : float or None
        Divergence by growth: :meth:`fit` raises :class:`~softkoop.deep.TrainingDiverged`
        when a minibatch loss exceeds ``divergence_factor · max(L_min, 1)``, L_min the lowest
        loss of the fit call so far (its first minibatch before the first step, then every
        epoch's mean), the 1 the loss scale of data scaled to [-1, 1]. >= 1; None or 0: only
        non-finite losses and gradients are detected.
    dynamics : {"linear", "bilinear"}
        Latent dynamics. "linear" (default, the thesis): z⁺ = K z + B u (+ c). "bilinear":
        z⁺ = K z + B u + Σ_i u_i H_i z (+ c), H_i (N_z × N_z) trained with the rest and
        zero-initialised (an untrained bilinear network is the linear one); needs m >= 1.
        The weights then hold ``H`` = [H_1 … H_m] (N_z × N_z·m). A bilinear network has no
        exact linear export (:meth:`to_linear_model` only offers the refitted ``"state"``
        map of a thesis network); control uses :meth:`to_model`.
    kinematics : softkoop.kinematics.KinematicChains, optional
        Kinematic decoder (thesis network only): the decoder MLP outputs a bending state per
        output block — relative rotations (ω_x, ω_y) and lengths of the tracking-point
        segments — and the outputs are its exact forward kinematics (C++, with its gradient),
        ``softkoop.deep._kinematic``. The bending state is scaled by its range over the
        training outputs. The outputs must be the chains' 3·n_points positions.
    kinematic_residual : bool
        With ``kinematics``: add a learned residual (in scaled output units, its last layer
        zero-initialised) to the forward kinematics.
    """

    def __init__(
        self,
        encoder=(72, 72, 72, 48),
        decoder=(48, 72, 72, 72),
        *,
        lambda1: float = 3.0,
        lambda2: float = 0.4,
        weight_decay: float = 0.0,
        n_steps: int = 1,
        n_delays: int = 0,
        activation: str = "elu",
        lr: float = 1e-3,
        betas=(0.9, 0.999),
        eps: float = 1e-8,
        dtype: str = "float64",
        threads: int = 1,
        seed: int = 0,
        koopman_max_norm: float | None = None,
        lr_schedule: str = "constant",
        lr_min: float = 0.0,
        output_map: str = "lstsq",
        state_inclusive: bool = False,
        warm_start: str | None = None,
        fixed_delay_rows: bool = True,
        train_linear_block: bool = False,
        output_scaling: str = "channel",
        divergence_factor: float | None = DEFAULT_DIVERGENCE_FACTOR,
        dynamics: str = "linear",
        kinematics=None,
        kinematic_residual: bool = False,
    ):
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics: expected 'linear' or 'bilinear', got {dynamics!r}")
        if not isinstance(state_inclusive, (bool, np.bool_)):
            raise TypeError(
                f"state_inclusive: expected a bool, got {type(state_inclusive).__name__}"
            )
        if warm_start not in (None, "edmd"):
            raise ValueError(f"warm_start: expected None or 'edmd', got {warm_start!r}")
        if warm_start is not None and not state_inclusive:
            raise ValueError(
                "warm_start='edmd' needs state_inclusive=True (the EDMD state must be "
                "part of the lifted state)"
            )
        enc = layer_widths(encoder, "encoder")
        no_residual = state_inclusive and (
            decoder is None
            or (
                isinstance(decoder, Sequence)
                and not isinstance(decoder, (str, bytes))
                and len(decoder) == 0
            )
        )
        dec = [] if no_residual else layer_widths(decoder, "decoder")
        if dec and enc[-1] != dec[0]:
            raise ValueError(
                f"decoder: input width decoder[0] = {dec[0]} must equal the encoder output "
                f"width encoder[-1] = {enc[-1]}"
            )
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation: expected one of {ACTIVATIONS[:4]}, got {activation!r}")
        if dtype not in DTYPES:
            raise ValueError(f"dtype: expected 'float64' or 'float32', got {dtype!r}")
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise TypeError(f"threads: expected an integer, got {type(threads).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
        check_lr_schedule(lr_schedule)
        if output_map not in ("lstsq", "state"):
            raise ValueError(f"output_map: expected 'lstsq' or 'state', got {output_map!r}")
        if output_scaling not in ("channel", "shared"):
            raise ValueError(
                f"output_scaling: expected 'channel' or 'shared', got {output_scaling!r}"
            )
        max_norm = (
            0.0
            if koopman_max_norm is None
            else positive_float(koopman_max_norm, "koopman_max_norm")
        )
        b1, b2 = (float(b) for b in betas)
        if not (0.0 <= b1 < 1.0 and 0.0 <= b2 < 1.0):
            raise ValueError(f"betas: both must be in [0, 1), got {betas!r}")
        self.config = {
            "encoder": enc,
            "decoder": dec,
            "lambda1": positive_float(lambda1, "lambda1", allow_zero=True),
            "lambda2": positive_float(lambda2, "lambda2", allow_zero=True),
            "weight_decay": positive_float(weight_decay, "weight_decay", allow_zero=True),
            "n_steps": positive_int(n_steps, "n_steps"),
            "n_delays": positive_int(n_delays, "n_delays", minimum=0),
            "activation": activation,
            "lr": positive_float(lr, "lr"),
            "betas": [b1, b2],
            "eps": positive_float(eps, "eps"),
            "dtype": dtype,
            "seed": int(seed),
            "koopman_max_norm": max_norm,
            "lr_schedule": lr_schedule,
            "lr_min": positive_float(lr_min, "lr_min", allow_zero=True),
            "output_map": output_map,
            "divergence_factor": check_divergence_factor(divergence_factor),
        }
        if state_inclusive:  # only then, so files and configs of thesis networks are unchanged
            self.config["state_inclusive"] = True
            self.config["warm_start"] = warm_start
            self.config["fixed_delay_rows"] = bool(fixed_delay_rows)
            self.config["train_linear_block"] = bool(train_linear_block)
        if output_scaling != "channel":  # only then, so files of earlier models are unchanged
            self.config["output_scaling"] = output_scaling
        if dynamics != "linear":  # only then, so files of linear models are unchanged
            self.config["dynamics"] = dynamics
        if kinematics is not None:
            from softkoop.deep._kinematic import kinematic_config

            if state_inclusive:
                raise ValueError(
                    "kinematics: the kinematic decoder replaces the thesis network's decoder; "
                    "use it with state_inclusive=False"
                )
            if not dec:
                raise ValueError("kinematics: needs a decoder MLP (decoder widths)")
            self.config["kinematic"] = kinematic_config(kinematics, kinematic_residual)
        elif kinematic_residual:
            raise ValueError("kinematic_residual: needs kinematics= (the kinematic decoder)")
        check_lr_range(self.config)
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
        kin = self.config.get("kinematic")
        if kin is not None:
            from softkoop.deep._kinematic import fit_scalers

            if p != 3 * kin["chains"]["n_points"]:
                raise ValueError(
                    f"Y: the kinematic decoder reads out {3 * kin['chains']['n_points']} "
                    f"outputs (3 per tracking point of its chains), the data have {p}"
                )
            if "q_centre" not in kin:  # build() without fit: identity scalers
                fit_scalers(kin, self.y_scaler or AffineScaler.identity(p))
        if self.bilinear and m == 0:
            raise ValueError(
                "U: dynamics='bilinear' needs at least one input channel (the term "
                "sum_i u_i H_i z); use dynamics='linear' for data without inputs"
            )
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
        return make_network(
            self.config,
            self._input_width(),
            self.n_inputs,
            self.threads,
            n_decoded=self.n_outputs if self.state_inclusive else 0,
        )

    def _require_built(self):
        if self._net is None:
            raise ValueError(
                "the network is not built yet; call fit(Y, U, ...) or build(p, m) first"
            )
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
    def bilinear(self) -> bool:
        """Whether the latent dynamics carry the bilinear term Σ_i u_i H_i z."""
        return self.config.get("dynamics", "linear") == "bilinear"

    @property
    def state_inclusive(self) -> bool:
        return bool(self.config.get("state_inclusive", False))

    def _fixed_rows(self) -> bool:
        return (
            self.state_inclusive
            and self.n_delays > 0
            and bool(self.config.get("fixed_delay_rows", True))
        )

    def _set_delay_shift(self) -> None:
        """Rows p..P of K, B, c = the exact shift ζ⁺[p:] = [y_k, …, y_{k-d+1}, u_k, …, u_{k-d+1}]
        (zero in the φ columns)."""
        p, m, d, P = self.n_outputs, self.n_inputs, self.n_delays, self._input_width()
        w = self.get_weights()
        K, B, c = w["K"], w["B"], w["koopman.bias"]
        K[p:P], B[p:P], c[p:P] = 0.0, 0.0, 0.0
        for j in range(d):  # y block j+1 of ζ⁺ = y block j of ζ
            K[p * (j + 1) : p * (j + 2), p * j : p * (j + 1)] = np.eye(p)
        off = p * (d + 1)
        if m:
            B[off : off + m] = np.eye(m)  # u block 0 of ζ⁺ = u_k
            for j in range(d - 1):
                K[off + m * (j + 1) : off + m * (j + 2), off + m * j : off + m * (j + 1)] = np.eye(
                    m
                )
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
            if name == "H":
                # The shift rows have no bilinear part; with the linear block frozen the ζ rows
                # keep the EDMD dynamics (plus K_ζφ) and the bilinear term acts on φ⁺ only:
                # Adam's ~lr steps on all N·m entries of a ζ row would perturb the EDMD rows
                # m times more than K_ζφ's and blow up the S-step rollouts.
                block = mask[off : off + rows * cols].reshape(cols, rows)
                block[:, : (P if freeze_linear else 0)] = 0.0
                if self._fixed_rows():
                    block[:, p:P] = 0.0
            if name in ("K", "B", "koopman.bias"):
                block = mask[off : off + rows * cols].reshape(cols, rows)  # (column, row) view
                if self._fixed_rows():
                    block[:, p:P] = 0.0
                if freeze_linear:
                    block[: P if name == "K" else cols, :P] = 0.0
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
                raise ValueError(
                    f"Y[{i}]: {y.shape[0]} samples, n_delays = {d} needs more than {d}"
                )
            T1 = y.shape[0] - d
            blocks = [y[d - j : d - j + T1] for j in range(d + 1)]
            if inputs and u.shape[1]:
                T = u.shape[0]
                blocks += [u[d - 1 - j : T - j] for j in range(d)]
            xs.append(np.concatenate(blocks, axis=1))
            vs.append(u[d:])
        return xs, vs

    def _scale_stacked(self, x):
        """Scale rows of stacked physical network inputs (n, width) block by block: d+1 output
        blocks, then (state-inclusive) d input blocks."""
        p, m, d = self.n_outputs, self.n_inputs, self.n_delays
        parts = [self.y_scaler.transform(x[:, j * p : (j + 1) * p]) for j in range(d + 1)]
        if self.state_inclusive and m:
            off = p * (d + 1)
            parts += [
                self.u_scaler.transform(x[:, off + j * m : off + (j + 1) * m]) for j in range(d)
            ]
        return np.concatenate(parts, axis=1)

    @property
    def latent_dim(self) -> int:
        if self.state_inclusive and self._net is not None:
            return int(self._net.latent)
        return int(self.config["encoder"][-1])

    @property
    def epochs_done(self) -> int:
        return int(self._net.epochs_done) if self._net is not None else 0

    def koopman_norm(self) -> dict:
        """Spectral norm ‖K‖₂ and spectral radius ρ(K) of the trained Koopman matrix (and ρ of
        the state-inclusive A if fitted): stability diagnostics for long rollouts."""
        K = self.get_weights()["K"]
        out = {
            "norm": float(np.linalg.norm(K, 2)),
            "radius": float(np.abs(np.linalg.eigvals(K)).max()),
        }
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
        y = np.concatenate(
            [
                self.y_scaler.inverse_transform(x[:, j * p : (j + 1) * p])
                for j in range(x.shape[1] // p)
            ],
            axis=1,
        )
        return y[0] if one else y

    def predict(self, Y, U) -> np.ndarray:
        """One-step predictions of y_{k+1} for rows Y (n, p) and U (n, m) → (n, p).

        With delays, Y rows are stacked histories (n, p(d+1)) as in :meth:`encode`
        (state-inclusive: the rows of ζ, (n, p(d+1) + m d)).
        """
        y = as_array(Y, "Y", ndim=2)
        u = as_array(U, "U", ndim=2)
        if y.shape[0] != u.shape[0]:
            raise ValueError(
                f"Y/U: need the same number of rows, got {y.shape[0]} and {u.shape[0]}"
            )
        d, p = self.n_delays, self.n_outputs
        if self.state_inclusive:
            net = self._require_built()
            z0 = self.encode(y)  # validates the width
            us = self.u_scaler.transform(u) if self.n_inputs else u
            Z = net.rollout_latent(np.atleast_2d(z0), np.ascontiguousarray(us[:, None, :]))
            return self.y_scaler.inverse_transform(net.decode(np.ascontiguousarray(Z[:, 1])))
        if d:
            if y.shape[1] != p * (d + 1):
                raise ValueError(
                    f"Y: expected {p * (d + 1)} columns (p·(n_delays+1)), got shape {y.shape}"
                )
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
            raise ValueError(
                "output='state' is the refitted map of a thesis network; a "
                "state-inclusive network's linear rollout is output='linear'"
            )
        if output == "state" and self.state_map_ is None:
            raise ValueError("output='state' needs the state-inclusive map; call fit first")
        d, p = self.n_delays, self.n_outputs
        y = as_array(y0, "y0", ndim=(1, 2) if d == 0 else (2, 3))
        u = as_array(U, "U", ndim=(2, 3))
        single = y.ndim == (1 if d == 0 else 2)
        if single != (u.ndim == 2):
            want = "(p,)" if d == 0 else "(n_delays+1, p)"
            raise ValueError(
                f"y0/U: give y0 {want} with U (T, m), or a leading batch axis on both; "
                f"got {y.shape} and {u.shape}"
            )
        if y.shape[-1] != p or (d and y.shape[-2] != d + 1):
            raise ValueError(
                f"y0: expected {p} channels and {d + 1} history rows, got shape {y.shape}"
            )
        y3 = (y[None] if single else y).reshape(-1, d + 1, p)
        u3 = u[None] if single else u
        if u3.shape[0] != y3.shape[0] or u3.shape[2] != self.n_inputs:
            raise ValueError(
                f"U: expected shape ({y3.shape[0]}, T, {self.n_inputs}), got {u.shape}"
            )
        us = (
            np.ascontiguousarray(self.u_scaler.transform(u3))
            if self.n_inputs
            else np.zeros(u3.shape)
        )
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
                    raise ValueError(
                        "output='linear' needs the least-squares map C_; call fit first"
                    )
                ys = Z.reshape(nb * T1, N) @ self.C_.T
        out = self.y_scaler.inverse_transform(ys).reshape(
            u3.shape[0], u3.shape[1] + 1, self.n_outputs
        )
        return out[0] if single else out

    def _past_inputs(self, u_past, nb):
        """Scaled past inputs (nb, d·m) newest first, from physical (d, m) / (nb, d, m)."""
        d, m = self.n_delays, self.n_inputs
        if u_past is None:
            raise ValueError(
                "u_past: needed with n_delays > 0, the d inputs before the current "
                "sample (oldest first)"
            )
        up = as_array(u_past, "u_past", ndim=(2, 3))
        up3 = up[None] if up.ndim == 2 else up
        if up3.shape != (nb, d, m):
            raise ValueError(
                f"u_past: expected shape ({nb}, {d}, {m}) (or ({d}, {m})), got {up.shape}"
            )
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

    # ------------------------------------------------------------------ weights & state
    def get_weights(self) -> dict[str, np.ndarray]:
        """Named float64 copies: ``encoder.<l>.weight`` (out, in), ``encoder.<l>.bias`` (out,),
        ``K`` (N, N), ``B`` (N, m), ``decoder.<l>.weight``, ``decoder.<l>.bias`` (torch.nn.Linear
        conventions: a layer computes f(W x + b)); state-inclusive: ``koopman.bias`` (N,);
        bilinear: ``H`` (N, N·m) = [H_1 … H_m]."""
        net = self._require_built()
        theta = net.get_parameters()
        out = {}
        for name, rows, cols, off, _ in net.layout:
            block = theta[off : off + rows * cols].reshape(cols, rows).T  # column-major in θ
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
            theta[off : off + rows * cols] = a.reshape(rows, cols).T.reshape(-1)
        extra = set(weights) - names
        if extra:
            raise ValueError(f"weights: unknown keys {sorted(extra)}")
        net.set_parameters(theta)

    def __repr__(self) -> str:
        c = self.config
        return (
            f"DeepKoopman(encoder={c['encoder']}, decoder={c['decoder']}, lambda1={c['lambda1']}, "
            f"lambda2={c['lambda2']}, n_steps={c['n_steps']}, activation={c['activation']!r}, "
            f"dtype={c['dtype']!r}, dynamics={c.get('dynamics', 'linear')!r}, "
            f"epochs_done={self.epochs_done})"
        )
