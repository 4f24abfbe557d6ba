"""Widen the latent features φ of a trained state-inclusive DeepKoopman, keeping its function.

Session 12 of issue 8 (benchmarks/results/deep.md) asked whether the whole-trajectory stage's
error floor is the latent size: a model trained at φ = 48 is given n_new more features and
trained on. The wider model starts as the same model:

* the new rows of the encoder's last layer are random (``--scale`` / √fan-in), bias zero;
* the new decoder input columns are zero, so the decoder does not see the new features yet;
* the columns of K from the new features into the old state are zero, so the old latent
  dynamics and every rollout are unchanged;
* the new rows of K, B and c are the one-step least-squares fit of φ_new(ζ_{k+1}) on
  [z_k, u_k, 1] over the training trajectories (ridge 1e-6 · n), the EDMD warm start applied to
  the new features. None of the three losses sees a latent directly (the metric loss L3
  compares decoded and data differences), so this is a choice of starting point, not a loss
  requirement: the new features begin as states that K carries forward the way the encoder
  would produce them along a trajectory, with a stable block if the fit is (the spectral
  radius is printed), rather than as arbitrary filters of u.

The script checks that the widened model's 300-step rollouts equal the original's and saves it
with fresh Adam moments; train it on with ``bench_deep.py --init OUT --encoder ... --decoder ...
--stage2-...``.

    python benchmarks/widen_deep.py MODEL DATA OUT --n-new 48 --scale 0.3 --holdout 40
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from softkoop.deep import DeepKoopman


def widen(old: DeepKoopman, Yfit, Ufit, n_new: int, scale: float, seed: int = 12) -> DeepKoopman:
    """The widened copy of ``old`` (module docstring), its new rows of K, B, c fitted on the
    physical trajectories (Yfit, Ufit); ``widen_info_`` holds the fit's figures."""
    cfg = old.config
    if not cfg.get("state_inclusive") or not cfg["decoder"]:
        raise SystemExit("widen_deep: needs a state-inclusive model with a residual decoder")
    phi0 = cfg["encoder"][-1]
    enc = cfg["encoder"][:-1] + [phi0 + n_new]
    dec = [phi0 + n_new] + cfg["decoder"][1:]
    new = DeepKoopman(enc, dec, lambda1=cfg["lambda1"], lambda2=cfg["lambda2"],
                      weight_decay=cfg["weight_decay"], n_steps=cfg["n_steps"],
                      n_delays=cfg["n_delays"], activation=cfg["activation"], lr=cfg["lr"],
                      dtype=cfg["dtype"], seed=1, lr_schedule=cfg["lr_schedule"],
                      lr_min=cfg["lr_min"], state_inclusive=True, warm_start=None,
                      fixed_delay_rows=cfg["fixed_delay_rows"],
                      train_linear_block=cfg["train_linear_block"],
                      output_scaling=cfg.get("output_scaling", "channel"))
    new.y_scaler, new.u_scaler = old.y_scaler, old.u_scaler
    new.build(old.n_outputs, old.n_inputs)
    wo = old.get_weights()
    N0, N = old.latent_dim, new.latent_dim
    m = wo["B"].shape[1]
    rng = np.random.default_rng(seed)
    w = {k: v for k, v in wo.items() if k.startswith(("encoder.", "decoder."))}
    last = f"encoder.{len(enc) - 1}"
    fan_in = wo[f"{last}.weight"].shape[1]
    w[f"{last}.weight"] = np.vstack([wo[f"{last}.weight"],
                                     rng.standard_normal((n_new, fan_in)) * scale / np.sqrt(fan_in)])
    w[f"{last}.bias"] = np.concatenate([wo[f"{last}.bias"], np.zeros(n_new)])
    w["decoder.0.weight"] = np.hstack([wo["decoder.0.weight"],
                                       np.zeros((wo["decoder.0.weight"].shape[0], n_new))])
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
    for x, v in zip(*new._stack(list(Yfit), list(Ufit))):
        z = new.encode(x)
        Z.append(z[:-1])
        Znext.append(z[1:, N0:])
        Us.append(new.u_scaler.transform(v[:len(z) - 1]))
    Z, Znext, Us = np.vstack(Z), np.vstack(Znext), np.vstack(Us)
    X = np.hstack([Z, Us, np.ones((len(Z), 1))])
    W = np.linalg.solve(X.T @ X + 1e-6 * len(X) * np.eye(X.shape[1]), X.T @ Znext).T
    K[N0:], B[N0:], c[N0:] = W[:, :N], W[:, N:N + m], W[:, -1]
    w["K"], w["B"], w["koopman.bias"] = K, B, c
    new.set_weights(w)
    new.widen_info_ = {
        "phi_new_std": float(Znext.std()), "phi_old_std": float(Z[:, N0 - phi0:].std()),
        "one_step_residual_rms": float(np.sqrt(np.mean((Znext - X @ W.T) ** 2))),
        "radius_new_block": float(np.abs(np.linalg.eigvals(K[N0:, N0:])).max()),
        "radius": float(np.abs(np.linalg.eigvals(K)).max())}
    return new


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", help="a saved state-inclusive DeepKoopman (.npz, or a checkpoint)")
    ap.add_argument("data", help="the accuracy data set (softkoop.data directory or .npz)")
    ap.add_argument("out", help="where to save the widened model")
    ap.add_argument("--n-new", type=int, default=48)
    ap.add_argument("--scale", type=float, default=0.3, help="new encoder rows: scale / sqrt(fan-in)")
    ap.add_argument("--holdout", type=int, default=40, help="held-out trajectories (not fitted on)")
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--max-fit", type=int, default=0,
                    help="fit the new rows on only the first N training trajectories (0: all)")
    args = ap.parse_args()
    from bench_deep import load_accuracy_data  # imports torch: only the command line needs it

    old = DeepKoopman.load(args.model)
    Ytr, Utr, Yte, Ute = load_accuracy_data(args.data)
    n_fit = len(Ytr) - args.holdout
    if args.max_fit:
        n_fit = min(n_fit, args.max_fit)
    new = widen(old, Ytr[:n_fit], Utr[:n_fit], args.n_new, args.scale, args.seed)
    d = new.n_delays
    n = min(50, len(Yte))
    po = old.simulate(Yte[:n, :d + 1], Ute[:n, d:], u_past=Ute[:n, :d] if d else None)
    pn = new.simulate(Yte[:n, :d + 1], Ute[:n, d:], u_past=Ute[:n, :d] if d else None)
    ref = Yte[:n, d:]
    rmse = lambda p: float(np.sqrt(np.mean((p[:, 1:] - ref[:, 1:]) ** 2)))  # noqa: E731
    info = dict(new.widen_info_, case="widen", model=args.model, n_new=args.n_new, scale=args.scale,
                encoder=new.config["encoder"], decoder=new.config["decoder"],
                rmse_first50_before=rmse(po), rmse_first50_after=rmse(pn),
                max_abs_rollout_change=float(np.abs(po - pn).max()))
    print(json.dumps(info), flush=True)
    if info["max_abs_rollout_change"] > 1e-3:
        raise SystemExit("widen_deep: the widened model's rollouts differ from the original's")
    new.save(args.out)


if __name__ == "__main__":
    main()
