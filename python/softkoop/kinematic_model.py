"""Koopman models on kinematic observables, with the exact forward-kinematics read-out.

The tracking-point positions y of a rod robot are a trigonometric function of the rods'
bending, while the bending responds nearly linearly to the muscle torques. So the model is
identified on the kinematic coordinates q = κ(y) of :class:`~softkoop.kinematics.KinematicChains`
(relative segment rotations in transported frames, segment lengths) instead of on y:

    ψ_k = ψ(q_k, …, q_{k-d}, u_{k-1}, …, u_{k-d}),   ψ_{k+1} = A ψ_k + B u_k [+ Σ_j u_{k,j} H_j ψ_k],

with any EDMD dictionary ψ (delays, monomials, RBFs, constant) over scaled q, and read out by

    y_k = g(ψ_k) = FK(q_k),   q_k = the q-part of ψ_k (unscaled),

the exact forward kinematics (``readout="exact"``), or by a least-squares linear map
y_k ≈ C ψ_k (``readout="linear"``). See docs/identification.md.

:class:`KinematicModel` wraps the inner model over q (a :class:`~softkoop.linear_model.LinearModel`
or :class:`~softkoop.bilinear.BilinearModel`) and implements the model protocol in the scaled
coordinates of y: ``output(z) = y_scaler.transform(FK(q_scaler.inverse_transform(C_q z)))``.
"""

from __future__ import annotations

import io
import json

import numpy as np

from softkoop._validation import as_array
from softkoop.kinematics import KinematicChains
from softkoop.linear_model import AffineScaler, LinearModel, _npz_target
from softkoop.model_protocol import Linearization

__all__ = ["KinematicModel", "KinematicEDMD"]


class KinematicModel:
    """A model over kinematic coordinates with an exact (or fitted linear) position read-out.

    Parameters
    ----------
    inner : LinearModel or BilinearModel
        The model over q: its outputs are the scaled coordinates q (its ``y_scaler`` is the
        q scaler) and its lift takes q histories.
    chains : KinematicChains
        The encoding q = κ(y) and the forward kinematics y = FK(q).
    y_scaler : AffineScaler
        Scaler of the physical outputs y (3 per tracking point, m).
    readout : {"exact", "linear"}
        "exact": y = FK(q); "linear": y = C_lin z with ``C_lin`` (p, N) fitted by least squares.
    C_lin : (p, N) array, needed for readout = "linear"
    """

    def __init__(
        self,
        inner,
        chains: KinematicChains,
        y_scaler: AffineScaler,
        *,
        readout: str = "exact",
        C_lin=None,
        info: dict | None = None,
    ):
        if readout not in ("exact", "linear"):
            raise ValueError(f"readout: expected 'exact' or 'linear', got {readout!r}")
        if inner.n_outputs != chains.n_coordinates:
            raise ValueError(
                f"inner: has {inner.n_outputs} outputs, the chains have "
                f"{chains.n_coordinates} kinematic coordinates"
            )
        if y_scaler.size != chains.n_outputs:
            raise ValueError(f"y_scaler: size {y_scaler.size} != {chains.n_outputs} outputs")
        self.inner, self.chains, self.y_scaler = inner, chains, y_scaler
        self.readout = readout
        self.C_lin = (
            None
            if C_lin is None
            else as_array(C_lin, "C_lin", shape=(chains.n_outputs, inner.n_state))
        )
        if readout == "linear" and self.C_lin is None:
            raise ValueError("C_lin: readout='linear' needs the fitted (p, N) output map")
        self.info = dict(info or {})

    n_state = property(lambda self: self.inner.n_state)
    n_inputs = property(lambda self: self.inner.n_inputs)
    n_outputs = property(lambda self: self.chains.n_outputs)
    n_delays = property(lambda self: self.inner.n_delays)
    u_scaler = property(lambda self: self.inner.u_scaler)
    q_scaler = property(lambda self: self.inner.y_scaler)

    def with_readout(self, readout: str) -> "KinematicModel":
        """The same model with the other read-out (the fitted C_lin is kept)."""
        return KinematicModel(
            self.inner,
            self.chains,
            self.y_scaler,
            readout=readout,
            C_lin=self.C_lin,
            info=self.info,
        )

    # -- protocol ------------------------------------------------------------------------
    def lift(self, y_hist, u_hist) -> np.ndarray:
        """Lifted state (N,) from physical histories y_hist (d+1, p), u_hist (d, m)."""
        y = as_array(y_hist, "y_hist", shape=(self.n_delays + 1, self.n_outputs))
        return self.inner.lift(self.chains.encode(y), u_hist)

    lift_history = lift

    def step(self, z, u) -> np.ndarray:
        """z_next (N,) of the inner model."""
        return self.inner.step(z, u)

    def _decode_scaled(self, Qs, jacobian: bool = False):
        q = self.q_scaler.inverse_transform(Qs)
        if not jacobian:
            return self.y_scaler.transform(self.chains.decode(q))
        y, J = self.chains.decode(q, jacobian=True)
        return self.y_scaler.transform(y), J * (
            self.q_scaler.half_range / self.y_scaler.half_range[:, None]
        )

    def output(self, z) -> np.ndarray:
        """Scaled outputs (p,) of a lifted state z (N,)."""
        z = as_array(z, "z", shape=(self.n_state,))
        if self.readout == "linear":
            return self.C_lin @ z
        return self._decode_scaled(self.inner.output(z))

    def output_jacobian(self, z) -> np.ndarray:
        """d output / d z (p, N): the forward-kinematics jacobian chained with the q map."""
        z = as_array(z, "z", shape=(self.n_state,))
        if self.readout == "linear":
            return self.C_lin.copy()
        _, Jq = self._decode_scaled(self.inner.output(z), jacobian=True)
        return Jq @ self.inner.output_jacobian(z)

    def _outputs_of(self, Qs, Z=None):
        """Scaled y of scaled q rows (..., n_q) (exact) or of states Z (linear)."""
        if self.readout == "linear":
            return Z @ self.C_lin.T
        shape = Qs.shape[:-1]
        return self._decode_scaled(Qs.reshape(-1, Qs.shape[-1])).reshape(shape + (-1,))

    def simulate(self, z0, U) -> np.ndarray:
        """Scaled outputs (T+1, p) of a rollout from z0 (N,) under scaled inputs U (T, m)."""
        return self.simulate_batch(np.asarray(z0)[None], np.asarray(U)[None])[0]

    def simulate_batch(self, Z0, U, *, threads: int = 1) -> np.ndarray:
        """Scaled outputs (B, T+1, p) of rollouts from Z0 (B, N) under U (B, T, m)."""
        if self.readout == "linear":
            Z = self._states(Z0, U)
            return Z @ self.C_lin.T
        return self._outputs_of(self.inner.simulate_batch(Z0, U, threads=threads))

    def _states(self, Z0, U):
        if hasattr(self.inner, "simulate_states"):
            return self.inner.simulate_states(Z0, U)
        z0 = as_array(Z0, "Z0", ndim=2, shape=(None, self.n_state))
        eye = LinearModel(self.inner.A, self.inner.B, np.eye(self.n_state))
        return eye.simulate_batch(z0, U)

    def predict(self, y_hist, u_hist, U) -> np.ndarray:
        """Physical rollout (T+1, p) from physical histories and physical inputs U (T, m)."""
        z0 = self.lift(y_hist, u_hist)
        u = as_array(U, "U", ndim=2, shape=(None, self.n_inputs))
        return self.y_scaler.inverse_transform(self.simulate(z0, self.u_scaler.transform(u)))

    def linearize(self, z_traj, u_traj) -> Linearization:
        """The inner model's affine dynamics with the read-out linearised along z_traj."""
        lin = self.inner.linearize(z_traj, u_traj)
        z = np.asarray(z_traj, dtype=np.float64)
        if self.readout == "linear":
            C = np.broadcast_to(self.C_lin, (z.shape[0],) + self.C_lin.shape).copy()
            return Linearization(lin.A, lin.B, lin.c, C, np.zeros((z.shape[0], self.n_outputs)))
        Qs = np.einsum("tqn,tn->tq", lin.C, z) + lin.y0
        Y, Jq = self._decode_scaled(Qs, jacobian=True)
        C = Jq @ lin.C
        y0 = Y - np.einsum("tpn,tn->tp", C, z)
        return Linearization(lin.A, lin.B, lin.c, C, y0)

    # -- persistence ---------------------------------------------------------------------
    def save(self, path) -> None:
        """Write to ``path`` (.npz): the inner model, the chains, the y scaler, the read-out."""
        buf = io.BytesIO()
        self.inner.save(buf)
        arrays = {
            "format": np.array("softkoop.KinematicModel/1"),
            "inner_kind": np.array(type(self.inner).__name__),
            "inner": np.frombuffer(buf.getvalue(), dtype=np.uint8),
            "chains": np.array(json.dumps(self.chains.spec())),
            "y_centre": self.y_scaler.centre,
            "y_half_range": self.y_scaler.half_range,
            "y_constant": self.y_scaler.constant,
            "readout": np.array(self.readout),
            "C_lin": np.zeros((0, 0)) if self.C_lin is None else self.C_lin,
            "info": np.array(json.dumps(self.info, default=str)),
        }
        np.savez(_npz_target(path), **arrays)

    @classmethod
    def load(cls, path) -> "KinematicModel":
        """Read a model written by :meth:`save`."""
        from softkoop.bilinear import BilinearModel

        with np.load(_npz_target(path), allow_pickle=False) as f:
            if "format" not in f or not str(f["format"]).startswith("softkoop.KinematicModel/"):
                raise ValueError(f"{path}: not a softkoop KinematicModel file")
            kinds = {"LinearModel": LinearModel, "BilinearModel": BilinearModel}
            inner = kinds[str(f["inner_kind"])].load(io.BytesIO(f["inner"].tobytes()))
            ys = AffineScaler(f["y_centre"], f["y_half_range"], f["y_constant"].astype(bool))
            C_lin = f["C_lin"] if f["C_lin"].size else None
            return cls(
                inner,
                KinematicChains.from_spec(json.loads(str(f["chains"]))),
                ys,
                readout=str(f["readout"]),
                C_lin=C_lin,
                info=json.loads(str(f["info"])),
            )

    def __repr__(self) -> str:
        return (
            f"KinematicModel({type(self.inner).__name__}, n_state={self.n_state}, "
            f"n_coordinates={self.chains.n_coordinates}, readout={self.readout!r})"
        )


class KinematicEDMD:
    """Identify a :class:`KinematicModel`: EDMD or bilinear EDMD on kinematic coordinates.

    Parameters
    ----------
    chains : KinematicChains or a rod model (softkoop.rod.RodModel)
        The tracking-point chains; a rod model gives them by
        :meth:`KinematicChains.from_rod_model` with the training outputs (fixed bases are
        detected from the data).
    form : {"linear", "bilinear"}
        The inner model: :class:`~softkoop.edmd.EDMD` or :class:`~softkoop.bilinear.BilinearEDMD`.
    readout : {"exact", "linear"}
        The read-out of the returned model (both are fitted; ``model_.with_readout`` switches).
    **edmd_params
        Passed to the inner estimator (delays, degree, rbf, alpha, structured, solver, ...).

    Attributes
    ----------
    model_ : KinematicModel; inner_ : the fitted inner estimator; chains_ : KinematicChains
    """

    def __init__(self, chains, form: str = "linear", readout: str = "exact", **edmd_params):
        if form not in ("linear", "bilinear"):
            raise ValueError(f"form: expected 'linear' or 'bilinear', got {form!r}")
        if readout not in ("exact", "linear"):
            raise ValueError(f"readout: expected 'exact' or 'linear', got {readout!r}")
        self.chains, self.form, self.readout = chains, form, readout
        self.edmd_params = dict(edmd_params)
        self.delays = int(self.edmd_params.get("delays", 1))

    def fit(self, Y, U) -> "KinematicEDMD":
        """Fit on physical trajectories (layout as :meth:`softkoop.edmd.EDMD.fit`)."""
        from softkoop.bilinear import BilinearEDMD
        from softkoop.edmd import EDMD, _trajectory_list

        Ys = _trajectory_list(Y, "Y")
        chains = self.chains
        if not isinstance(chains, KinematicChains):
            chains = KinematicChains.from_rod_model(chains, Ys)
        if Ys[0].shape[1] != chains.n_outputs:
            raise ValueError(
                f"Y: expected {chains.n_outputs} columns (3 per tracking point), "
                f"got {Ys[0].shape[1]}"
            )
        Qs = [chains.encode(y) for y in Ys]
        est = (EDMD if self.form == "linear" else BilinearEDMD)(**self.edmd_params)
        est.fit(Qs, U)
        y_scaler = AffineScaler.fit(np.concatenate(Ys), "Y")
        # The fitted linear read-out: least squares of scaled y_k on ψ_k over the training set.
        Us = _trajectory_list(U, "U")
        d = est.delays
        G = np.zeros((est.n_features_, est.n_features_))
        R = np.zeros((est.n_features_, chains.n_outputs))
        for q, u, y in zip(Qs, Us, Ys):
            if u.shape[0] == q.shape[0] - 1:
                u = np.concatenate([u, u[-1:]])
            Z = est.model_.lift_trajectory(q, u)
            G += Z.T @ Z
            R += Z.T @ y_scaler.transform(y[d : d + Z.shape[0]])
        C_lin = np.linalg.lstsq(G, R, rcond=None)[0].T
        info = {"identifier": "KinematicEDMD", "form": self.form, **est.model_.info}
        self.chains_, self.inner_ = chains, est
        self.model_ = KinematicModel(
            est.model_, chains, y_scaler, readout=self.readout, C_lin=C_lin, info=info
        )
        return self
