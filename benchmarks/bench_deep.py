"""Epoch time of the C++ DeepKoopman training loop against the same network in PyTorch (CPU).

Same architecture, losses (eq. 3.9 with S-step prediction), batch size, dtype, thread count
and number of windows per epoch, measured in the same process. Prints one JSON line per case:
case, dtype, threads, ms_per_epoch for softkoop and torch, samples_per_s, ratio
(torch wall time / softkoop wall time, > 1 means softkoop is faster) and cpu_ratio (the same
with process CPU time, less sensitive to other load on a shared machine), and the 1-minute load
average at the end of the case (the machine is shared). Median of repeats, the two engines'
epochs alternated (_side_by_side.timed_pairs), with the min/median/max of the per-pair ratios.

    PYTHONPATH=python python benchmarks/bench_deep.py [--quick]

With ``--accuracy DATA`` it instead trains the thesis arm network on a data set made by the
rod engine and reports rollout errors (horizons 1..300) of the decoder, the linear output
maps and EDMD on the same split, plus a learning curve. ``--state-inclusive --warm-start
--monitor rollout`` trains the state-inclusive network warm-started from EDMD and keeps the
epoch with the best rollout RMSE on held-out training trajectories; ``--case grid`` with the
grid widths runs the 4×4 grid:

    PYTHONPATH=python python benchmarks/bench_deep.py --accuracy DATA --case grid \
        --encoder 1616,1616,1616,816 --decoder 816,1616,1616,1616 --lambda1 5 --lambda2 0.7 \
        --state-inclusive --warm-start --monitor rollout --holdout 4 --lr 1e-4
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np
import torch

from softkoop import _core
from softkoop.deep import DeepKoopman

from _side_by_side import timed_pairs
import _record

CASES = {
    # name: (p, m, encoder, decoder, lambda1, lambda2, windows per epoch)
    "arm": (18, 10, [72, 72, 72, 48], [48, 72, 72, 72], 3.0, 0.4, 12800),
    "grid": (720, 48, [1616, 1616, 1616, 816], [816, 1616, 1616, 1616], 5.0, 0.7, 512),
}


class TorchKoopman(torch.nn.Module):
    def __init__(self, weights: dict, n_enc: int, n_dec: int, dtype):
        super().__init__()
        self.P = torch.nn.ParameterDict(
            {
                k.replace(".", "_"): torch.nn.Parameter(torch.tensor(v, dtype=dtype))
                for k, v in weights.items()
            }
        )
        self.n_enc, self.n_dec = n_enc, n_dec

    def mlp(self, prefix, n, x):
        for i in range(n):
            x = torch.nn.functional.linear(
                x, self.P[f"{prefix}_{i}_weight"], self.P[f"{prefix}_{i}_bias"]
            )
            if i < n - 1:
                x = torch.nn.functional.elu(x)
        return x

    def loss(self, X, U, lambda1, lambda2):
        mse = torch.nn.functional.mse_loss
        z = self.mlp("encoder", self.n_enc, X[0])
        D0 = self.mlp("decoder", self.n_dec, z)
        D1 = self.mlp("decoder", self.n_dec, self.mlp("encoder", self.n_enc, X[1]))
        L2 = 0
        for j in range(1, len(X)):
            z = z @ self.P["K"].T + U[j - 1] @ self.P["B"].T
            L2 = L2 + mse(self.mlp("decoder", self.n_dec, z), X[j])
        L3 = torch.abs(mse(D1, D0) - mse(X[1], X[0]))
        return mse(D0, X[0]) + lambda1 * L2 + lambda2 * L3


def make_data(p, m, n_windows, S, seed=0):
    rng = np.random.default_rng(seed)
    T = 100
    n_traj = max(1, int(np.ceil(n_windows / (T - S + 1))))
    t = np.linspace(0, 1, T + 1)
    Y = np.sin(
        2
        * np.pi
        * (
            t[None, :, None] * rng.uniform(0.5, 2, (n_traj, 1, p))
            + rng.uniform(0, 1, (n_traj, 1, p))
        )
    )
    U = rng.uniform(-1, 1, (n_traj, T, m))
    return Y, U


def bench_case(name, dtype, threads, S, repeats, epochs_per_repeat=1):
    p, m, enc, dec, l1, l2, n_win = CASES[name]
    Y, U = make_data(p, m, n_win, S)
    model = DeepKoopman(
        enc,
        dec,
        lambda1=l1,
        lambda2=l2,
        n_steps=S,
        activation="elu",
        dtype=dtype,
        threads=threads,
        seed=0,
    )
    model.build(p, m)
    win = model._windows(Y, U)
    n = len(win)
    net = model._net
    weights = model.get_weights()
    # softkoop: each repeat trains one more epoch (fit is resume-aware: `epochs` is the total).
    net.fit(win, 1, 128, 0, 1e-4, 0.9, 0.999, 1e-8)  # warm-up (allocations)

    def softkoop_block():
        net.fit(win, net.epochs_done + epochs_per_repeat, 128, 0, 1e-4, 0.9, 0.999, 1e-8)

    # torch: the same windows, batch, dtype and thread count.
    torch.set_num_threads(threads)
    tdt = torch.float64 if dtype == "float64" else torch.float32
    tm = TorchKoopman(weights, len(enc), len(dec), tdt)
    opt = torch.optim.Adam(tm.parameters(), lr=1e-4)
    # Windows in the same layout (trajectory-major) as the core builds them.
    Xw = [[] for _ in range(S + 1)]
    Uw = [[] for _ in range(S)]
    for y, u in zip(Y, U):
        k = np.arange(len(u) - S + 1)
        for j in range(S + 1):
            Xw[j].append(y[k + j])
        for j in range(S):
            Uw[j].append(u[k + j])
    X = [torch.tensor(np.concatenate(x), dtype=tdt) for x in Xw]
    Ut = [torch.tensor(np.concatenate(u), dtype=tdt) for u in Uw]
    assert X[0].shape[0] == n
    gen = torch.Generator().manual_seed(0)

    def torch_epoch():
        perm = torch.randperm(n, generator=gen)
        for s in range(0, n, 128):
            idx = perm[s : s + 128]
            opt.zero_grad(set_to_none=True)
            loss = tm.loss([x[idx] for x in X], [u[idx] for u in Ut], l1, l2)
            loss.backward()
            opt.step()

    def torch_block():
        for _ in range(epochs_per_repeat):
            torch_epoch()

    torch_epoch()  # warm-up
    # Alternated blocks (torch, softkoop, torch, ...): a shared VM has slow phases of seconds that
    # would bias whichever engine ran its repeats during one.
    (b, bc), (a, ac), pairs = timed_pairs(torch_block, softkoop_block, repeats)
    a, ac, b, bc = (x / epochs_per_repeat for x in (a, ac, b, bc))
    return {
        "case": f"{name}_epoch",
        "dtype": dtype,
        "threads": threads,
        "n_steps": S,
        "windows_per_epoch": n,
        "batch_size": 128,
        "softkoop_ms": round(a * 1e3, 2),
        "torch_ms": round(b * 1e3, 2),
        "softkoop_samples_per_s": round(n / a),
        "torch_samples_per_s": round(n / b),
        "ratio": round(b / a, 3),
        "pair_ratio_min_median_max": [
            round(x, 3) for x in (min(pairs), statistics.median(pairs), max(pairs))
        ],
        "softkoop_cpu_ms": round(ac * 1e3, 2),
        "torch_cpu_ms": round(bc * 1e3, 2),
        "cpu_ratio": round(bc / ac, 3),
        "repeats": repeats,
        "isa": _core.deep.kernel_isa(dtype),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "machine": f"{platform.processor() or platform.machine()}, 2 cores shared",
    }


# ---------------------------------------------------------------------------------- accuracy
HORIZONS = (1, 5, 10, 25, 50, 300)


def load_accuracy_data(path, split_seed=0):
    """(Ytr, Utr, Yte, Ute) physical arrays. A ``softkoop.data`` directory keeps its own
    train/validation split; an ``.npz`` with Y (n, T+1, p), U (n, T, m) is split 80/20 by
    trajectory with a seeded permutation."""
    import os

    if os.path.isdir(path):
        from softkoop import data

        ds = data.open_dataset(path)
        tr, va = ds.train, ds.validation
        return np.asarray(tr.y), np.asarray(tr.u), np.asarray(va.y), np.asarray(va.u)
    d = np.load(path)
    Y, U = d["Y"], d["U"]
    perm = np.random.default_rng(split_seed).permutation(Y.shape[0])
    n_tr = int(round(0.8 * Y.shape[0]))
    tr, te = np.sort(perm[:n_tr]), np.sort(perm[n_tr:])
    return Y[tr], U[tr], Y[te], U[te]


def horizon_errors(pred, ref, horizons=HORIZONS):
    """RMSE and max abs error over rollout steps 1..h (all trajectories and coordinates; step 0
    is the initial condition), for each horizon h (capped at the rollout length), and the
    largest per-trajectory RMSE ("max_traj_rmse", the grid target's figure)."""
    err = pred - ref
    T = err.shape[1] - 1
    out = {}
    for h in horizons:
        e = err[:, 1 : min(h, T) + 1]
        out[str(h)] = {
            "rmse": float(np.sqrt(np.mean(e**2))),
            "max_abs": float(np.abs(e).max()),
            "max_traj_rmse": float(np.sqrt(np.mean(e**2, axis=(1, 2))).max()),
        }
    return out


def linear_model_rollouts(lm, Y, U):
    """Open-loop rollouts of a LinearModel from the lift of each trajectory's first
    n_delays + 1 samples (physical units, aligned with Y[:, n_delays:])."""
    d = lm.n_delays
    out = []
    for y, u in zip(Y, U):
        z0 = lm.lift_history(y[: d + 1], u[:d])
        out.append(lm.y_scaler.inverse_transform(lm.simulate(z0, lm.u_scaler.transform(u[d:]))))
    return np.stack(out)


def edmd_baseline(Ytr, Utr, delays=1):
    """softkoop.EDMD with the thesis arm dictionary (delays 1, degree 1), as in the main job."""
    from softkoop.edmd import EDMD

    U_pad = [np.vstack([u, u[-1:]]) for u in Utr]  # EDMD pairs Y[k] with U[k]: pad the last row
    return EDMD(delays=delays, degree=1).fit(list(Ytr), U_pad).model_


def accuracy(args):
    Ytr, Utr, Yte, Ute = load_accuracy_data(args.data)
    if args.max_train:
        Ytr, Utr = Ytr[: args.max_train], Utr[: args.max_train]
    # Model selection (monitor = rollout) uses trajectories held out of the training set, never
    # the test set the tables report.
    n_hold = args.holdout if args.monitor != "loss" else 0
    Yfit, Ufit = Ytr[: len(Ytr) - n_hold], Utr[: len(Utr) - n_hold]
    Yval, Uval = Ytr[len(Ytr) - n_hold :], Utr[len(Utr) - n_hold :]
    enc = [int(w) for w in args.encoder.split(",")]
    dec = None if args.decoder in ("", "none") else [int(w) for w in args.decoder.split(",")]
    si = args.state_inclusive
    model = DeepKoopman(
        enc,
        dec,
        lambda1=args.lambda1,
        lambda2=args.lambda2,
        n_steps=args.n_steps,
        n_delays=args.n_delays,
        activation=args.activation,
        lr=args.lr,
        lr_schedule=args.lr_schedule,
        lr_min=args.lr_min,
        koopman_max_norm=args.koopman_max_norm or None,
        dtype=args.dtype,
        threads=args.threads,
        seed=0,
        state_inclusive=si,
        warm_start="edmd" if args.warm_start else None,
        output_scaling=args.output_scaling,
    )
    d = args.n_delays
    h0 = Yte[:, : d + 1] if d else Yte[:, 0]  # initial history; the rollout covers samples d..T
    u_past = Ute[:, :d] if d else None
    Yref = Yte[:, d:]
    n_mon = min(len(Yte), 50)
    t0, c0 = time.perf_counter(), time.process_time()

    def test_rmse(output, n=None):
        n = len(Yte) if n is None else n
        pred = model.simulate(
            h0[:n], Ute[:n, d:], output=output, u_past=None if u_past is None else u_past[:n]
        )
        return float(np.sqrt(np.mean((pred[:, 1:] - Yref[:n, 1:]) ** 2)))

    def curve_line(epoch, entry):
        line = {
            "case": f"{args.case}_learning_curve",
            "epoch": epoch,
            "train_loss": entry.get("loss"),
            "monitor_loss": entry.get("val_loss"),
            "val_rollout_rmse": entry.get("val_rollout_rmse"),
            "val_rollout_rmse_linear": entry.get("val_rollout_rmse_linear"),
            f"test_decoder_rmse_first{n_mon}": test_rmse("decoder", n_mon),
            "elapsed_s": round(time.perf_counter() - t0, 1),
            "cpu_s": round(time.process_time() - c0, 1),
        }
        if si:
            line[f"test_linear_rmse_first{n_mon}"] = test_rmse("linear", n_mon)
        kn = model.koopman_norm()
        line.update(k_norm=kn["norm"], k_radius=kn["radius"])
        print(json.dumps(line), flush=True)

    def cb(e):
        if e["epoch"] % args.eval_every == 0 or e["epoch"] == args.epochs:
            curve_line(e["epoch"], e)
        return time.perf_counter() - t0 < args.budget_s

    if args.monitor != "loss":
        validation = (Yval, Uval)
    else:  # the loss on the first 50 samples of the test set, monitoring only
        validation = (Yte[:, :51], Ute[:, :50])
    if args.init:  # stage 1 done before (a saved model or checkpoint of this data and split)
        model = DeepKoopman.load(args.init, threads=args.threads)
        if model.n_delays != d or model.config["encoder"] != enc:
            raise SystemExit(f"--init {args.init}: n_delays/encoder differ from the arguments")
    else:
        model.fit(
            Yfit,
            Ufit,
            epochs=args.epochs,
            batch_size=args.batch_size,
            validation=validation,
            callback=cb,
            checkpoint=args.checkpoint,
            checkpoint_every=5,
            resume=args.checkpoint if args.resume else None,
            monitor=args.monitor,
            patience=args.patience,
        )
    stage1 = {"epochs": model.epochs_done, "best": model.best_}
    if args.stage2_epochs:  # horizon curriculum: refine on whole trajectories (deep.py)
        s2 = args.stage2_steps or (Ufit.shape[1] - d)
        model.set_training_options(
            n_steps=s2,
            lr=args.stage2_lr,
            lr_schedule=args.stage2_lr_schedule,
            lr_min=args.stage2_lr_min,
        )
        e1 = model.epochs_done
        args.eval_every, args.epochs = args.stage2_eval_every, e1 + args.stage2_epochs
        args.budget_s = time.perf_counter() - t0 + args.stage2_budget_s  # its own budget
        b2 = args.stage2_batch_size or args.batch_size
        model.fit(
            Yfit,
            Ufit,
            epochs=e1 + args.stage2_epochs,
            batch_size=b2,
            validation=validation,
            callback=cb,
            monitor=args.monitor,
            keep_weights=True,
        )
        stage1["stage2"] = {
            "n_steps": s2,
            "lr": args.stage2_lr,
            "lr_schedule": args.stage2_lr_schedule,
            "lr_min": args.stage2_lr_min,
            "batch_size": b2,
            "epochs": args.stage2_epochs,
            "epochs_done": model.epochs_done - e1,
            "best": model.best_,
        }
    train_s, train_cpu = time.perf_counter() - t0, time.process_time() - c0
    edmd_d = d if args.edmd_delays < 0 else args.edmd_delays
    edmd = edmd_baseline(Ytr, Utr, delays=edmd_d)
    tables = {"decoder": horizon_errors(model.simulate(h0, Ute[:, d:], u_past=u_past), Yref)}
    if si:
        tables["linear_exact"] = horizon_errors(
            linear_model_rollouts(model.to_linear_model(), Yte, Ute), Yref
        )
    else:
        tables["linear_lstsq"] = horizon_errors(
            linear_model_rollouts(model.to_linear_model("lstsq"), Yte, Ute), Yref
        )
        tables["linear_state"] = horizon_errors(
            linear_model_rollouts(model.to_linear_model("state"), Yte, Ute), Yref
        )
    tables[f"edmd_delay{edmd_d}"] = horizon_errors(
        linear_model_rollouts(edmd, Yte, Ute), Yte[:, edmd.n_delays :]
    )
    res = {
        "case": f"{args.case}_accuracy",
        "data": args.data,
        "n_train": int(Yfit.shape[0]),
        "n_holdout": int(n_hold),
        "n_test": int(Yte.shape[0]),
        "T": int(Ute.shape[1]) - d,
        "epochs": model.epochs_done,
        "n_steps": args.n_steps,
        "n_delays": d,
        "encoder": enc,
        "decoder": dec,
        "state_inclusive": si,
        "warm_start": bool(args.warm_start),
        "monitor": args.monitor,
        "best": model.best_,
        "initial_validation": model.initial_validation_,
        "stages": stage1,
        "init": args.init,
        "output_scaling": model.config.get("output_scaling", "channel"),
        "koopman_max_norm": args.koopman_max_norm,
        "lr": args.lr,
        "lr_schedule": args.lr_schedule,
        "dtype": args.dtype,
        "activation": args.activation,
        "train_seconds": round(train_s, 1),
        "train_cpu_seconds": round(train_cpu, 1),
        "koopman": model.koopman_norm(),
        "errors": tables,
        "edmd_train_trajectories": int(Ytr.shape[0]),
        "machine": platform.processor() or platform.machine(),
    }
    res["ratio"] = tables[f"edmd_delay{edmd_d}"]["300"]["rmse"] / tables["decoder"]["300"]["rmse"]
    print(json.dumps(res), flush=True)
    if args.save:
        model.save(args.save)


def add_accuracy_args(ap):
    ap.add_argument(
        "--accuracy",
        metavar="DATA",
        help="instead of timing: train on a softkoop.data directory (its train/validation "
        "split) or an .npz with Y (n, T+1, p), U (n, T, m) (80/20 split by trajectory) "
        "and report rollout errors at horizons 1..300 for the decoder, the linear "
        "maps and EDMD (long: minutes to hours)",
    )
    ap.add_argument("--case", default="arm", help="label of the JSON lines (arm, grid)")
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--encoder", default="72,72,72,48")
    ap.add_argument(
        "--decoder", default="48,72,72,72", help="'none': no residual (state-inclusive)"
    )
    ap.add_argument("--lambda1", type=float, default=3.0)
    ap.add_argument("--lambda2", type=float, default=0.4)
    ap.add_argument("--n-steps", type=int, default=1)
    ap.add_argument("--n-delays", type=int, default=0)
    ap.add_argument(
        "--koopman-max-norm", type=float, default=0.0, help="0: unconstrained K (thesis)"
    )
    ap.add_argument("--activation", default="elu")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--lr-schedule", default="constant")
    ap.add_argument("--lr-min", type=float, default=0.0)
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--state-inclusive",
        action="store_true",
        help="z = [zeta; phi(zeta)], decoder = selection + residual (deep.py)",
    )
    ap.add_argument(
        "--warm-start",
        action="store_true",
        help="initialise K, B, c from EDMD (needs --state-inclusive)",
    )
    ap.add_argument(
        "--monitor",
        default="loss",
        choices=("loss", "rollout", "rollout_linear"),
        help="best-epoch selection; rollout monitors use --holdout training trajectories",
    )
    ap.add_argument(
        "--holdout",
        type=int,
        default=40,
        help="training trajectories held out for the rollout monitor",
    )
    ap.add_argument("--patience", type=int, default=None)
    ap.add_argument(
        "--edmd-delays", type=int, default=-1, help="EDMD baseline delays (-1: --n-delays)"
    )
    ap.add_argument("--eval-every", type=int, default=5)
    ap.add_argument("--budget-s", type=float, default=1e9, help="stop after this training time")
    ap.add_argument(
        "--max-train", type=int, default=0, help="use only this many training trajectories"
    )
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--save", default=None)
    ap.add_argument("--output-scaling", default="channel", choices=("channel", "shared"))
    ap.add_argument("--init", default=None, help="skip stage 1: load this saved model/checkpoint")
    ap.add_argument(
        "--stage2-epochs",
        type=int,
        default=0,
        help="then train this many epochs on whole trajectories (keep_weights)",
    )
    ap.add_argument("--stage2-steps", type=int, default=0, help="stage-2 n_steps (0: T - n_delays)")
    ap.add_argument("--stage2-lr", type=float, default=1e-5)
    ap.add_argument("--stage2-eval-every", type=int, default=25)
    ap.add_argument("--stage2-budget-s", type=float, default=1e9)
    ap.add_argument(
        "--stage2-batch-size", type=int, default=0, help="stage-2 batch (0: --batch-size)"
    )
    ap.add_argument("--stage2-lr-schedule", default="constant", help="stage-2 step-size schedule")
    ap.add_argument("--stage2-lr-min", type=float, default=0.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="arm only, fewer repeats")
    ap.add_argument("--cases", default="arm,grid")
    ap.add_argument("--thread-counts", default="1,2")
    ap.add_argument("--dtypes", default="float32,float64")
    add_accuracy_args(ap)
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args()
    if args.record:
        _record.tee_json_lines(__file__)
    if args.accuracy:
        args.data = args.accuracy
        accuracy(args)
        return
    repeats = 3 if args.quick else 5
    for name in args.cases.split(","):
        for dtype in args.dtypes.split(","):
            for threads in (int(t) for t in args.thread_counts.split(",")):
                for S in (1,) if name == "grid" else (1, 5):
                    r = bench_case(name, dtype, threads, S, repeats if name == "arm" else 2)
                    print(json.dumps(r), flush=True)
                if args.quick:
                    break


if __name__ == "__main__":
    main()
