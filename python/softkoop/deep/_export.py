"""Linear exports of a trained :class:`~softkoop.deep.DeepKoopman` for control, and the EDMD
warm start of a state-inclusive network (docs/deep_koopman.md, "Linear exports").

Two output maps of a thesis network, both fitted on the training data at the end of ``fit``:
``"lstsq"`` (the trained K, B and a least-squares C from latents to outputs) and ``"state"``
(a state-inclusive lift [x; u_past; 1; ψ(x)] with A, B refitted by ridge least squares and an
exact selection C). A state-inclusive network's export is exact: its lifted state already
carries the outputs.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array
from softkoop.deep._data import shared_half_range
from softkoop.deep._network import make_network
from softkoop.linear_model import LinearModel


class EncoderLift:
    """Picklable ``lift(y_hist, u_hist) -> z`` for :class:`LinearModel`.

    Holds the architecture and the parameter vector; the C++ network is rebuilt on first use
    (and after unpickling). ``y_hist`` is (n_delays + 1, p) scaled, oldest first; ``u_hist``
    (n_delays, m) scaled, oldest first. ``state_inclusive=False``: z = ψ(x) (u_hist unused);
    True: z = [x; u_{k-1}, …, u_{k-d}; 1; ψ(x)] with x = [y_k, …, y_{k-d}] (newest first), so
    the outputs are the first p entries of z.
    """

    def __init__(
        self,
        config: dict,
        theta: np.ndarray,
        n_outputs: int,
        n_inputs: int,
        state_inclusive: bool = False,
    ):
        # A network built with config["state_inclusive"] always gives z = [ζ; 1; φ(ζ)], with
        # ζ = [y_k, …, y_{k-d}, u_{k-1}, …, u_{k-d}] its input (``softkoop.deep`` docstring).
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
            self._net = make_network(
                self.config, p_net, self.n_inputs, threads=1, n_decoded=self.n_outputs if si else 0
            )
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
            return np.concatenate([z[: zeta.size], [1.0], z[zeta.size :]])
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


class LinearExport:
    """Linear models out of a trained :class:`~softkoop.deep.DeepKoopman`: the output maps
    fitted at the end of training, the EDMD warm start and :meth:`to_linear_model`
    (docs/deep_koopman.md, "Linear exports"). Mixed into ``DeepKoopman``."""

    def _warm_start_edmd(self, ys, us) -> None:
        """Set the ζ block of K, c, B to ``softkoop.EDMD(delays=d, degree=1)`` fitted on the
        training trajectories (dictionary [ζ; 1], the same scalers: both are fitted on the same
        data), the φ block decoupled (zero rows and columns of K, zero c_φ and B_φ) and the
        residual's last layer zero, so the network's rollouts are EDMD's."""
        import warnings

        from softkoop.edmd import EDMD

        d, P = self.n_delays, self._input_width()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # conditioning notes of EDMD are not ours to raise
            edmd = EDMD(delays=d, degree=1).fit(list(ys), list(us))
        lm = edmd.model_
        # EDMD scales each channel on its own; with output_scaling="shared" the network's
        # half-ranges differ, and ζ_net = R ζ_edmd channel-wise (same centres), so EDMD's model
        # in the network's coordinates is R A R⁻¹, R c, R B: the same rollouts.
        expect = shared_half_range(edmd.y_scaler_) if self.shared_output_scale else edmd.y_scaler_
        same = (
            np.array_equal(edmd.y_scaler_.centre, self.y_scaler.centre)
            and np.array_equal(expect.half_range, self.y_scaler.half_range)
            and np.array_equal(edmd.u_scaler_.centre, self.u_scaler.centre)
            and np.array_equal(edmd.u_scaler_.half_range, self.u_scaler.half_range)
        )
        if not same or lm.A.shape != (P + 1, P + 1):
            raise RuntimeError(
                "warm_start='edmd': EDMD's scaling or dictionary [ζ; 1] does not "
                "match the network input (internal error)"
            )
        R = np.concatenate(
            [
                np.tile(edmd.y_scaler_.half_range / self.y_scaler.half_range, d + 1),
                np.ones(self.n_inputs * d),
            ]
        )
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
            shift_exact = bool(
                np.array_equal(K[p:P], fixed["K"][p:P])
                and np.array_equal(B[p:P], fixed["B"][p:P])
                and not c[p:P].any()
            )
            K[p:P], B[p:P], c[p:P] = fixed["K"][p:P], fixed["B"][p:P], 0.0
        last = [k for k in w if k.startswith("decoder.") and k.endswith(".weight")]
        if last:
            name = max(last, key=lambda k: int(k.split(".")[1]))
            w[name] = np.zeros_like(w[name])
            w[name[: -len("weight")] + "bias"] = np.zeros_like(w[name[: -len("weight")] + "bias"])
        self.set_weights(w)
        self.warm_start_info_ = {
            "edmd_fit": dict(edmd.fit_info_),
            "shift_rows_exact": shift_exact,
            "constant_row_exact": bool(
                np.array_equal(lm.A[P], np.eye(P + 1)[P]) and not lm.B[P].any()
            ),
        }

    def _fit_output_map(self, ys, max_samples: int = 50000) -> None:
        """Least-squares C from encoded (scaled) training states to scaled outputs."""
        xs, _ = self._stack([self.y_scaler.transform(y) for y in ys], [y[1:] for y in ys])
        x = np.concatenate(xs, axis=0)
        if x.shape[0] > max_samples:  # deterministic, evenly spread subsample
            x = x[np.linspace(0, x.shape[0] - 1, max_samples).astype(np.int64)]
        z = self._net.encode(np.ascontiguousarray(x))
        sol, *_ = np.linalg.lstsq(z, x[:, : self.n_outputs], rcond=None)
        self.C_ = np.ascontiguousarray(sol.T)

    def _state_features(self, y_scaled, u_scaled):
        """State-inclusive lift of one scaled trajectory: rows k = d..T of
        [x_k; u_{k-1}, …, u_{k-d}; 1; ψ(x_k)] (``softkoop.deep`` docstring)."""
        d = self.n_delays
        (x,), _ = self._stack([y_scaled], [u_scaled])
        T = u_scaled.shape[0]
        uh = [u_scaled[d - 1 - j : T - j] for j in range(d)] if self.n_inputs else []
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
            V = np.concatenate([F[:-1], usc[self.n_delays :]], axis=1)
            g, r = V.T @ V, V.T @ F[1:]
            gram, rhs = (g, r) if gram is None else (gram + g, rhs + r)
        n_z = rhs.shape[1]
        lam = ridge * max(np.trace(gram) / gram.shape[0], 1e-300)
        W = np.linalg.solve(gram + lam * np.eye(gram.shape[0]), rhs)
        self.state_map_ = (np.ascontiguousarray(W[:n_z].T), np.ascontiguousarray(W[n_z:].T))

    def to_model(self):
        """The trained network as a model-protocol model (:mod:`softkoop.model_protocol`):
        latent state z, its (linear or bilinear) dynamics and the decoder read-out, in scaled
        coordinates; picklable. See :class:`~softkoop.deep.DeepKoopmanModel`."""
        from softkoop.deep._protocol_model import DeepKoopmanModel

        net = self._require_built()
        return DeepKoopmanModel(
            self.config,
            net.get_parameters(),
            self.n_outputs,
            self.n_inputs,
            self.y_scaler,
            self.u_scaler,
        )

    def to_linear_model(self, output_map: str | None = None) -> LinearModel:
        """Export a :class:`LinearModel` (scaled coordinates) for control.

        Parameters
        ----------
        output_map : {"lstsq", "state"}, optional
            Default: the constructor's ``output_map``. "lstsq": ``z+ = K z + B u, y = C_ z`` with the trained K, B, the encoder as lift and
            the least-squares output map. "state": the state-inclusive lift
            ``z = [x; u_{k-1..k-d}; 1; ψ(x)]``, A and B refitted by least squares, and
            ``C = [I_p 0]`` an exact selection (``softkoop.deep`` docstring). Both lifts are picklable
            :class:`EncoderLift` objects evaluating on a (n_delays + 1, p) scaled history.
            A state-inclusive network ignores it: its export is exact, ``z = [ζ; 1; φ(ζ)]``,
            ``A = [[K_ζζ, c_ζ, K_ζφ], [0, 1, 0], [K_φζ, c_φ, K_φφ]]``, ``B = [B_ζ; 0; B_φ]``,
            ``C = [I_p 0]`` (its rollout is ``simulate(output="linear")``).
        """
        net = self._require_built()
        if output_map is None:
            output_map = self.config.get("output_map", "lstsq")
        if self.bilinear and (self.state_inclusive or output_map != "state"):
            raise ValueError(
                "to_linear_model: a bilinear network (dynamics='bilinear') has no exact linear "
                "export (its K, B drop the sum_i u_i H_i z term); use to_model() for the "
                "bilinear model (model protocol, linearize along a trajectory), or "
                "output_map='state' on a thesis network for a refitted linear map"
            )
        if self.state_inclusive:
            return self._exact_linear_model()
        if output_map not in ("lstsq", "state"):
            raise ValueError(f"output_map: expected 'lstsq' or 'state', got {output_map!r}")
        if self.C_ is None or (output_map == "state" and self.state_map_ is None):
            raise ValueError(
                "to_linear_model needs a trained model with its output map; call fit first"
            )
        info = {
            "source": "DeepKoopman",
            "output_map": output_map,
            "epochs": self.epochs_done,
            "config": dict(self.config),
        }
        if output_map == "lstsq":
            w = self.get_weights()
            lift = EncoderLift(self.config, net.get_parameters(), self.n_outputs, self.n_inputs)
            return LinearModel(
                w["K"],
                w["B"],
                self.C_,
                y_scaler=self.y_scaler,
                u_scaler=self.u_scaler,
                lift=lift,
                n_delays=self.n_delays,
                info=info,
            )
        A, B = self.state_map_
        C = np.zeros((self.n_outputs, A.shape[0]))
        C[:, : self.n_outputs] = np.eye(self.n_outputs)
        lift = EncoderLift(
            self.config, net.get_parameters(), self.n_outputs, self.n_inputs, state_inclusive=True
        )
        return LinearModel(
            A,
            B,
            C,
            y_scaler=self.y_scaler,
            u_scaler=self.u_scaler,
            lift=lift,
            n_delays=self.n_delays,
            info=info,
        )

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
        C[:, : self.n_outputs] = np.eye(self.n_outputs)
        lift = EncoderLift(self.config, self._net.get_parameters(), self.n_outputs, self.n_inputs)
        info = {
            "source": "DeepKoopman",
            "output_map": "exact",
            "epochs": self.epochs_done,
            "config": dict(self.config),
        }
        return LinearModel(
            np.ascontiguousarray(A),
            np.ascontiguousarray(B_lm),
            C,
            y_scaler=self.y_scaler,
            u_scaler=self.u_scaler,
            lift=lift,
            n_delays=self.n_delays,
            info=info,
        )
