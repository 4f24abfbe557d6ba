"""A trained :class:`~softkoop.deep.DeepKoopman` as a model-protocol model
(:mod:`softkoop.model_protocol`): the latent state z, its dynamics and the decoder read-out,
in the network's scaled coordinates (docs/deep_koopman.md, "The model protocol").

    z_{k+1} = K z_k + B u_k (+ Σ_i u_{k,i} H_i z_k if bilinear) (+ c if state-inclusive)
    y_k = ψ⁻¹(z_k)   (the decoder; state-inclusive: z[:p] + r(φ); kinematic: the forward
                      kinematics of the decoded bending state, plus a residual)
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array
from softkoop.deep._network import make_network
from softkoop.model_protocol import Linearization, check_linearize_args

__all__ = ["DeepKoopmanModel"]


def _activation_derivative(name: str, pre: np.ndarray) -> np.ndarray:
    """f'(a) of the hidden activations at pre-activations ``pre`` (ELU with α = 1)."""
    if name == "tanh":
        return 1.0 - np.tanh(pre) ** 2
    if name == "elu":
        return np.where(pre > 0, 1.0, np.exp(np.minimum(pre, 0.0)))
    if name == "relu":
        return (pre > 0).astype(float)
    return np.ones_like(pre)


class DeepKoopmanModel:
    """The latent dynamics and decoder of a trained deep Koopman network (model protocol).

    Built by :meth:`DeepKoopman.to_model`; holds the configuration, the parameter vector θ and
    the scalers, and rebuilds its C++ network on first use (so it pickles). All methods work in
    the scaled coordinates of ``y_scaler`` / ``u_scaler``, except :meth:`lift`, which takes
    physical histories as the protocol says.

    Attributes: ``n_state`` (N_z, the latent width), ``n_inputs`` (m), ``n_outputs`` (p),
    ``n_delays`` (d), ``y_scaler``, ``u_scaler``, ``bilinear`` (whether H is part of f).
    """

    def __init__(self, config: dict, theta, n_outputs: int, n_inputs: int, y_scaler, u_scaler):
        self.config = dict(config)
        self.theta = np.array(theta, dtype=np.float64)
        self.n_outputs = int(n_outputs)
        self.n_inputs = int(n_inputs)
        self.n_delays = int(self.config.get("n_delays", 0))
        self.y_scaler = y_scaler
        self.u_scaler = u_scaler
        self.state_inclusive = bool(self.config.get("state_inclusive", False))
        self.bilinear = self.config.get("dynamics", "linear") == "bilinear"
        self._net = None
        self._weights = None
        net = self._network()
        self.n_state = int(net.latent)

    # ------------------------------------------------------------------ internals
    def _network(self):
        if self._net is None:
            d, p, m = self.n_delays, self.n_outputs, self.n_inputs
            width = p * (d + 1) + (m * d if self.state_inclusive else 0)
            self._net = make_network(
                self.config, width, m, threads=1, n_decoded=p if self.state_inclusive else 0
            )
            self._net.set_parameters(self.theta)
        return self._net

    def weights(self) -> dict[str, np.ndarray]:
        """Named float64 blocks of θ (as :meth:`DeepKoopman.get_weights`)."""
        if self._weights is None:
            out = {}
            for name, rows, cols, off, _ in self._network().layout:
                block = self.theta[off : off + rows * cols].reshape(cols, rows).T
                out[name] = block[:, 0].copy() if name.endswith(".bias") else block.copy()
            self._weights = out
        return self._weights

    def _H(self) -> np.ndarray:
        """H as (m, N, N) (zeros for linear dynamics)."""
        N, m = self.n_state, self.n_inputs
        if not self.bilinear:
            return np.zeros((m, N, N))
        Hw = self.weights()["H"]  # (N, N·m) = [H_1 … H_m]
        return np.ascontiguousarray(Hw.reshape(N, m, N).transpose(1, 0, 2))

    def _state(self, z, name="z") -> np.ndarray:
        return as_array(z, name, shape=(self.n_state,))

    def _decode(self, Z) -> np.ndarray:
        """Scaled outputs (n, p) of latent states Z (n, N)."""
        X = self._network().decode(np.ascontiguousarray(Z))
        return X[:, : self.n_outputs]

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_net"] = None
        state["_weights"] = None
        return state

    # ------------------------------------------------------------------ the protocol
    def lift(self, y_hist, u_hist=None) -> np.ndarray:
        """z (N,) from physical histories y_hist (d+1, p) and u_hist (d, m), oldest first."""
        d, p, m = self.n_delays, self.n_outputs, self.n_inputs
        y = as_array(y_hist, "y_hist", shape=(d + 1, p))
        x = self.y_scaler.transform(y)[::-1].reshape(-1)  # newest first
        if self.state_inclusive and d and m:
            u = as_array(u_hist, "u_hist", shape=(d, m))
            x = np.concatenate([x, self.u_scaler.transform(u)[::-1].reshape(-1)])
        return self._network().encode(np.ascontiguousarray(x[None]))[0]

    def step(self, z, u) -> np.ndarray:
        """z_next (N,) from z (N,) and a scaled input u (m,)."""
        z = self._state(z)
        u = as_array(u, "u", shape=(self.n_inputs,))
        return self._network().rollout_latent(z[None], np.ascontiguousarray(u[None, None]))[0, 1]

    def output(self, z) -> np.ndarray:
        """Scaled output y (p,) of a latent state z (N,): the decoder."""
        return self._decode(self._state(z)[None])[0]

    def output_jacobian(self, z) -> np.ndarray:
        """d output / d z at z: (p, N), the decoder's Jacobian (chain rule through its layers)."""
        z = self._state(z)
        w = self.weights()
        p, N = self.n_outputs, self.n_state
        n_layers = sum(1 for k in w if k.startswith("decoder.") and k.endswith(".weight"))
        J = np.zeros((p, N))
        if self.state_inclusive:
            J[:, :p] = np.eye(p)
            if n_layers == 0:
                return J
            F = int(self.config["encoder"][-1])  # the φ rows, last in z
            x, cols = z[N - F :], slice(N - F, N)
        else:
            x, cols = z, slice(0, N)
        act = self.config["activation"]
        D = np.eye(x.size)
        for layer in range(n_layers):
            W, b = w[f"decoder.{layer}.weight"], w[f"decoder.{layer}.bias"]
            pre = W @ x + b
            D = W @ D
            x = pre
            if layer + 1 < n_layers:
                D = _activation_derivative(act, pre)[:, None] * D
                x = self._activate(act, pre)
        kin = self.config.get("kinematic")
        if kin is not None:  # the forward-kinematics head after the MLP (x = its output)
            from softkoop.deep._kinematic import head_jacobian

            _, Jh = head_jacobian(kin, x, p)
            D = Jh @ D
        J[:, cols] += D[:p]
        return J

    @staticmethod
    def _activate(name: str, pre: np.ndarray) -> np.ndarray:
        if name == "tanh":
            return np.tanh(pre)
        if name == "elu":
            return np.where(pre > 0, pre, np.expm1(np.minimum(pre, 0.0)))
        if name == "relu":
            return np.maximum(pre, 0.0)
        return pre

    def simulate_states(self, Z0, U) -> np.ndarray:
        """Latent rollouts (B, T+1, N) from Z0 (B, N) under scaled U (B, T, m), in C++."""
        Z0 = as_array(Z0, "Z0", ndim=2, shape=(None, self.n_state))
        U = as_array(U, "U", ndim=3, shape=(Z0.shape[0], None, self.n_inputs))
        return self._network().rollout_latent(np.ascontiguousarray(Z0), np.ascontiguousarray(U))

    def simulate(self, z0, U) -> np.ndarray:
        """Scaled outputs (T+1, p) of a rollout from z0 (N,) under scaled inputs U (T, m)."""
        z0 = self._state(z0, "z0")
        U = as_array(U, "U", ndim=2, shape=(None, self.n_inputs))
        return self.simulate_batch(z0[None], U[None])[0]

    def simulate_batch(self, Z0, U, *, threads: int = 1) -> np.ndarray:
        """Scaled outputs (B, T+1, p) of rollouts from Z0 (B, N) under U (B, T, m).

        The latent rollout and the decoder run in C++ as batched products over all B
        trajectories (``threads`` is accepted for the protocol; the network's own kernels run
        on the calling thread).
        """
        Z = self.simulate_states(Z0, U)
        nb, T1, N = Z.shape
        return self._decode(Z.reshape(nb * T1, N)).reshape(nb, T1, self.n_outputs)

    def linearize(self, z_traj, u_traj) -> Linearization:
        """A_k = K + Σ_i ū_i H_i, B_k = B + [H_1 z̄_k … H_m z̄_k], C_k = decoder Jacobian at z̄_k."""
        z, u = check_linearize_args(self, z_traj, u_traj)
        w = self.weights()
        K, B = w["K"], w["B"]
        H = self._H()
        A = K[None] + np.einsum("ti,ijk->tjk", u, H)
        Bk = B[None] + np.einsum("ijk,tk->tji", H, z[:-1])
        f = np.stack([self.step(z[k], u[k]) for k in range(u.shape[0])]) if u.shape[0] else z[:0]
        c = f - np.einsum("tij,tj->ti", A, z[:-1]) - np.einsum("tij,tj->ti", Bk, u)
        C = np.stack([self.output_jacobian(zk) for zk in z])
        g = self._decode(z)
        y0 = g - np.einsum("tij,tj->ti", C, z)
        return Linearization(A, Bk, c, C, y0)

    def __repr__(self) -> str:
        kind = "bilinear" if self.bilinear else "linear"
        return (
            f"DeepKoopmanModel({kind} dynamics, N={self.n_state}, p={self.n_outputs}, "
            f"m={self.n_inputs}, n_delays={self.n_delays})"
        )
