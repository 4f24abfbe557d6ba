"""Widen the latent features φ of a saved state-inclusive DeepKoopman (``DeepKoopman.widen``),
check that its rollouts are unchanged on held-out trajectories and save it with fresh Adam
moments; train it on with ``bench_deep.py --init OUT --encoder ... --decoder ... --stage2-...``.

    python benchmarks/widen_deep.py MODEL DATA OUT --n-new 48 --scale 0.3 --holdout 40
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from softkoop.deep import DeepKoopman

# The widened model of benchmarks/results/deep.md shuffled its minibatches with seed 1; keep it
# so that the published run reproduces (DeepKoopman.widen keeps the original model's seed).
_RESULTS_SEED = 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", help="a saved state-inclusive DeepKoopman (.npz, or a checkpoint)")
    ap.add_argument("data", help="the accuracy data set (softkoop.data directory or .npz)")
    ap.add_argument("out", help="where to save the widened model")
    ap.add_argument("--n-new", type=int, default=48)
    ap.add_argument(
        "--scale", type=float, default=0.3, help="new encoder rows: scale / sqrt(fan-in)"
    )
    ap.add_argument("--holdout", type=int, default=40, help="held-out trajectories (not fitted on)")
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument(
        "--max-fit",
        type=int,
        default=0,
        help="fit the new rows on only the first N training trajectories (0: all)",
    )
    args = ap.parse_args()
    from bench_deep import load_accuracy_data  # imports torch: only the command line needs it

    old = DeepKoopman.load(args.model)
    Ytr, Utr, Yte, Ute = load_accuracy_data(args.data)
    n_fit = len(Ytr) - args.holdout
    if args.max_fit:
        n_fit = min(n_fit, args.max_fit)
    new = old.widen(args.n_new, Ytr[:n_fit], Utr[:n_fit], scale=args.scale, seed=args.seed)
    new.config["seed"] = _RESULTS_SEED
    d = new.n_delays
    n = min(50, len(Yte))
    po = old.simulate(Yte[:n, : d + 1], Ute[:n, d:], u_past=Ute[:n, :d] if d else None)
    pn = new.simulate(Yte[:n, : d + 1], Ute[:n, d:], u_past=Ute[:n, :d] if d else None)
    ref = Yte[:n, d:]
    rmse = lambda p: float(np.sqrt(np.mean((p[:, 1:] - ref[:, 1:]) ** 2)))  # noqa: E731
    info = dict(
        new.widen_info_,
        case="widen",
        model=args.model,
        n_new=args.n_new,
        scale=args.scale,
        encoder=new.config["encoder"],
        decoder=new.config["decoder"],
        rmse_first50_before=rmse(po),
        rmse_first50_after=rmse(pn),
        max_abs_rollout_change=float(np.abs(po - pn).max()),
    )
    print(json.dumps(info), flush=True)
    if info["max_abs_rollout_change"] > 1e-3:
        raise SystemExit("widen_deep: the widened model's rollouts differ from the original's")
    new.save(args.out)


if __name__ == "__main__":
    main()
