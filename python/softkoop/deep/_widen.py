"""Widening the latent features φ of a trained state-inclusive
:class:`~softkoop.deep.DeepKoopman` while keeping its function (docs/deep_koopman.md,
"Widening").

The wider model starts as the same model:

* the new rows of the encoder's last layer are random (``scale`` / √fan-in), bias zero;
* the new decoder input columns are zero, so the decoder does not see the new features yet;
* the columns of K from the new features into the old state are zero, so the old latent
  dynamics and every rollout are unchanged;
* the new rows of K, B and c are the one-step ridge least-squares fit (ridge 1e-6 · n) of
  φ_new(ζ_{k+1}) on [z_k, u_k, 1] over the given trajectories, the EDMD warm start applied to
  the new features. No loss sees a latent directly (the metric loss L3 compares decoded and
  data differences), so this is a choice of starting point: the new features begin as states
  that K carries forward the way the encoder produces them along a trajectory, rather than as
  arbitrary filters of u.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import positive_float, positive_int
from softkoop.deep._data import trajectories

_RIDGE = 1e-6  # relative to the number of pairs


class Widening:
    """:meth:`widen`, mixed into ``DeepKoopman``."""

    def widen(self, n_new: int, Y, U, *, scale: float = 0.3, seed: int = 12):
        """A copy of this model with ``n_new`` more latent features and the same rollouts.

        Parameters
        ----------
        n_new : int
            Latent features φ to add (>= 1); ``encoder[-1]`` and ``decoder[0]`` grow by it.
        Y, U : trajectories (physical units) in the layouts of :meth:`fit`
            The data the new rows of K, B, c are fitted on (usually the training set).
        scale : float
            Standard deviation of the new encoder rows times √fan-in.
        seed : int
            Seeds the new encoder rows.

        Returns
        -------
        DeepKoopman
            Built, with this model's scalers and options (fresh Adam moments, no history);
            ``widen_info_`` holds the fit's diagnostics: the spread of old and new features,
            the one-step residual RMS of the new rows and the spectral radii of the new block
            and of K.

        Raises
        ------
        ValueError
            The model is not a trained state-inclusive network with a residual decoder, or bad
            arguments or data.
        """
        if self.bilinear:
            raise ValueError(
                "widen: a bilinear network (dynamics='bilinear') cannot be widened yet (the new "
                "rows of H are not fitted); widen a linear network or train a wider one"
            )
        self._require_built()
        cfg = self.config
        if not cfg.get("state_inclusive") or not cfg["decoder"]:
            raise ValueError(
                "widen: needs a state-inclusive model with a residual decoder "
                "(state_inclusive=True and a decoder)"
            )
        n_new = positive_int(n_new, "n_new")
        scale = positive_float(scale, "scale")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
        ys, us = trajectories(Y, U)
        phi0 = cfg["encoder"][-1]
        enc = cfg["encoder"][:-1] + [phi0 + n_new]
        dec = [phi0 + n_new] + cfg["decoder"][1:]
        new = type(self)(enc, dec, state_inclusive=True, dtype=cfg["dtype"], threads=self.threads)
        new.config = dict(cfg, encoder=enc, decoder=dec, warm_start=None)
        new.y_scaler, new.u_scaler = self.y_scaler, self.u_scaler
        new.build(self.n_outputs, self.n_inputs)
        wo = self.get_weights()
        N0, N = self.latent_dim, new.latent_dim
        m = wo["B"].shape[1]
        rng = np.random.default_rng(seed)
        w = {k: v for k, v in wo.items() if k.startswith(("encoder.", "decoder."))}
        last = f"encoder.{len(enc) - 1}"
        fan_in = wo[f"{last}.weight"].shape[1]
        w[f"{last}.weight"] = np.vstack(
            [wo[f"{last}.weight"], rng.standard_normal((n_new, fan_in)) * scale / np.sqrt(fan_in)]
        )
        w[f"{last}.bias"] = np.concatenate([wo[f"{last}.bias"], np.zeros(n_new)])
        w["decoder.0.weight"] = np.hstack(
            [wo["decoder.0.weight"], np.zeros((wo["decoder.0.weight"].shape[0], n_new))]
        )
        K = np.zeros((N, N))
        K[:N0, :N0] = wo["K"]
        B = np.zeros((N, m))
        B[:N0] = wo["B"]
        c = np.zeros(N)
        c[:N0] = wo["koopman.bias"]
        w["K"], w["B"], w["koopman.bias"] = K, B, c
        new.set_weights(w)  # new rows of K, B, c still zero: fit them on the new features
        Z, Znext, Us = [], [], []
        # ζ_k stacked as the network's own input (physical units; encode scales them), u_k aligned.
        for x, v in zip(*new._stack(ys, us)):
            z = new.encode(x)
            Z.append(z[:-1])
            Znext.append(z[1:, N0:])
            Us.append(new.u_scaler.transform(v[: len(z) - 1]))
        Z, Znext, Us = np.vstack(Z), np.vstack(Znext), np.vstack(Us)
        X = np.hstack([Z, Us, np.ones((len(Z), 1))])
        W = np.linalg.solve(X.T @ X + _RIDGE * len(X) * np.eye(X.shape[1]), X.T @ Znext).T
        K[N0:], B[N0:], c[N0:] = W[:, :N], W[:, N : N + m], W[:, -1]
        w["K"], w["B"], w["koopman.bias"] = K, B, c
        new.set_weights(w)
        new.widen_info_ = {
            "phi_new_std": float(Znext.std()),
            "phi_old_std": float(Z[:, N0 - phi0 :].std()),
            "one_step_residual_rms": float(np.sqrt(np.mean((Znext - X @ W.T) ** 2))),
            "radius_new_block": float(np.abs(np.linalg.eigvals(K[N0:, N0:])).max()),
            "radius": float(np.abs(np.linalg.eigvals(K)).max()),
        }
        return new
