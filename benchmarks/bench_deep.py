"""Epoch time of the C++ DeepKoopman training loop against the same network in PyTorch (CPU).

Same architecture, losses (eq. 3.9 with S-step prediction), batch size, dtype, thread count
and number of windows per epoch, measured in the same process. Prints one JSON line per case:
case, dtype, threads, ms_per_epoch for softkoop and torch, samples_per_s, ratio
(torch wall time / softkoop wall time, > 1 means softkoop is faster) and cpu_ratio (the same
with process CPU time, less sensitive to other load on a shared machine), and the 1-minute load
average at the end of the case (the machine is shared). Median of repeats.

    PYTHONPATH=python python benchmarks/bench_deep.py [--quick]

With ``--accuracy DATA.npz`` it instead trains the thesis arm network on a data set made by the
rod engine and reports 300-step rollout errors against linear EDMD on the same split.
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

CASES = {
    # name: (p, m, encoder, decoder, lambda1, lambda2, windows per epoch)
    "arm": (18, 10, [72, 72, 72, 48], [48, 72, 72, 72], 3.0, 0.4, 12800),
    "grid": (720, 48, [1616, 1616, 1616, 816], [816, 1616, 1616, 1616], 5.0, 0.7, 512),
}


class TorchKoopman(torch.nn.Module):
    def __init__(self, weights: dict, n_enc: int, n_dec: int, dtype):
        super().__init__()
        self.P = torch.nn.ParameterDict({k.replace(".", "_"): torch.nn.Parameter(torch.tensor(v, dtype=dtype))
                                         for k, v in weights.items()})
        self.n_enc, self.n_dec = n_enc, n_dec

    def mlp(self, prefix, n, x):
        for i in range(n):
            x = torch.nn.functional.linear(x, self.P[f"{prefix}_{i}_weight"], self.P[f"{prefix}_{i}_bias"])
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
    Y = np.sin(2 * np.pi * (t[None, :, None] * rng.uniform(0.5, 2, (n_traj, 1, p))
                            + rng.uniform(0, 1, (n_traj, 1, p))))
    U = rng.uniform(-1, 1, (n_traj, T, m))
    return Y, U


def bench_case(name, dtype, threads, S, repeats, epochs_per_repeat=1):
    p, m, enc, dec, l1, l2, n_win = CASES[name]
    Y, U = make_data(p, m, n_win, S)
    model = DeepKoopman(enc, dec, lambda1=l1, lambda2=l2, n_steps=S, activation="elu", dtype=dtype,
                        threads=threads, seed=0)
    model.build(p, m)
    win = model._windows(Y, U)
    n = len(win)
    net = model._net
    weights = model.get_weights()
    # softkoop: each repeat trains one more epoch (fit is resume-aware: `epochs` is the total).
    net.fit(win, 1, 128, 0, 1e-4, 0.9, 0.999, 1e-8)  # warm-up (allocations)
    sk, sk_cpu = [], []
    for r in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        net.fit(win, net.epochs_done + epochs_per_repeat, 128, 0, 1e-4, 0.9, 0.999, 1e-8)
        sk.append((time.perf_counter() - t0) / epochs_per_repeat)
        sk_cpu.append((time.process_time() - c0) / epochs_per_repeat)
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
            idx = perm[s:s + 128]
            opt.zero_grad(set_to_none=True)
            loss = tm.loss([x[idx] for x in X], [u[idx] for u in Ut], l1, l2)
            loss.backward()
            opt.step()

    torch_epoch()  # warm-up
    tt, tt_cpu = [], []
    for r in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(epochs_per_repeat):
            torch_epoch()
        tt.append((time.perf_counter() - t0) / epochs_per_repeat)
        tt_cpu.append((time.process_time() - c0) / epochs_per_repeat)
    a, b = statistics.median(sk), statistics.median(tt)
    ac, bc = statistics.median(sk_cpu), statistics.median(tt_cpu)
    return {"case": f"{name}_epoch", "dtype": dtype, "threads": threads, "n_steps": S,
            "windows_per_epoch": n, "batch_size": 128,
            "softkoop_ms": round(a * 1e3, 2), "torch_ms": round(b * 1e3, 2),
            "softkoop_samples_per_s": round(n / a), "torch_samples_per_s": round(n / b),
            "ratio": round(b / a, 3), "softkoop_cpu_ms": round(ac * 1e3, 2),
            "torch_cpu_ms": round(bc * 1e3, 2), "cpu_ratio": round(bc / ac, 3), "repeats": repeats,
            "isa": _core.deep.kernel_isa(dtype),
            "load_avg_1min": round(os.getloadavg()[0], 2),
            "machine": f"{platform.processor() or platform.machine()}, 2 cores shared"}


# ---------------------------------------------------------------------------------- accuracy
def edmd_delay_rollout(Ytr, Utr, Yte, Ute, ridge=1e-8):
    """Linear EDMD with one delay (thesis arm: ζ = [y_k, y_{k-1}, u_{k-1}], ψ = [ζ; 1], C = [I 0]),
    least squares on scaled data, rolled out from the two first test samples (physical units)."""
    lo, hi = Ytr.min(axis=(0, 1)), Ytr.max(axis=(0, 1))
    c, h = (hi + lo) / 2, np.where(hi - lo > 1e-12, (hi - lo) / 2, 1.0)
    ys, yt = (Ytr - c) / h, (Yte - c) / h

    def lift(y_k, y_km1, u_km1):
        return np.concatenate([y_k, y_km1, u_km1, np.ones(y_k.shape[:-1] + (1,))], axis=-1)

    Z = lift(ys[:, 1:-1], ys[:, :-2], Utr[:, :-1])            # ζ_k for k = 1..T-1
    V = np.concatenate([Z, Utr[:, 1:]], axis=-1).reshape(-1, Z.shape[-1] + Utr.shape[-1])
    target = ys[:, 2:].reshape(-1, ys.shape[-1])                # y_{k+1}
    G = np.linalg.solve(V.T @ V + ridge * np.eye(V.shape[1]), V.T @ target)
    y_prev, y_cur = yt[:, 0], yt[:, 1]
    out = [yt[:, 0], yt[:, 1]]
    for k in range(1, Ute.shape[1]):
        y_next = np.concatenate([lift(y_cur, y_prev, Ute[:, k - 1]), Ute[:, k]], axis=-1) @ G
        y_prev, y_cur = y_cur, y_next
        out.append(y_next)
    return np.stack(out, axis=1) * h + c


def accuracy(args):
    d = np.load(args.data)
    Y, U = d["Y"], d["U"]
    n = Y.shape[0]
    rng = np.random.default_rng(0)
    perm = rng.permutation(n)
    n_tr = int(round(0.8 * n))
    tr, te = np.sort(perm[:n_tr]), np.sort(perm[n_tr:])
    Ytr, Utr, Yte, Ute = Y[tr], U[tr], Y[te], U[te]
    if args.max_train:
        Ytr, Utr = Ytr[: args.max_train], Utr[: args.max_train]
    model = DeepKoopman([72, 72, 72, 48], [48, 72, 72, 72], lambda1=3.0, lambda2=0.4,
                        n_steps=args.n_steps, n_delays=args.n_delays, activation=args.activation, lr=args.lr,
                        dtype=args.dtype, threads=args.threads, seed=0)
    d = args.n_delays
    h0 = Yte[:, :d + 1] if d else Yte[:, 0]  # initial history; the rollout covers samples d..T
    Yref = Yte[:, d:]
    t0 = time.perf_counter()
    curve = []

    def cb(e):
        if e["epoch"] % args.eval_every == 0 or e["epoch"] == args.epochs:
            pred = model.simulate(h0, Ute[:, d:])
            rm = float(np.sqrt(np.mean((pred - Yref) ** 2)))
            curve.append({"epoch": e["epoch"], "train_loss": e["loss"], "val_loss": e.get("val_loss"),
                          "test_rmse_300": rm, "elapsed_s": round(time.perf_counter() - t0, 1)})
            print(json.dumps({"case": "arm_learning_curve", **curve[-1]}), flush=True)
        return time.perf_counter() - t0 < args.budget_s

    model.fit(Ytr, Utr, epochs=args.epochs, batch_size=128, validation=(Yte[:, :51], Ute[:, :50]),
              callback=cb, checkpoint=args.checkpoint, checkpoint_every=5,
              resume=args.checkpoint if args.resume else None)
    train_s = time.perf_counter() - t0
    pred = model.simulate(h0, Ute[:, d:])
    lin = model.simulate(h0, Ute[:, d:], output="linear")
    edmd = edmd_delay_rollout(Ytr, Utr, Yte, Ute)[:, d:]
    Yte = Yref
    err = pred - Yte
    res = {"case": "arm_accuracy", "n_train": int(Ytr.shape[0]), "n_test": int(Yte.shape[0]),
           "T": int(Ute.shape[1]) - d, "epochs": model.epochs_done, "n_steps": args.n_steps,
           "n_delays": d,
           "dtype": args.dtype, "activation": args.activation, "train_seconds": round(train_s, 1),
           "rmse_decoder": float(np.sqrt(np.mean(err ** 2))), "max_abs_decoder": float(np.abs(err).max()),
           "rmse_linear_C": float(np.sqrt(np.mean((lin - Yte) ** 2))),
           "max_abs_linear_C": float(np.abs(lin - Yte).max()),
           "rmse_edmd_delay1": float(np.sqrt(np.mean((edmd - Yte) ** 2))),
           "max_abs_edmd_delay1": float(np.abs(edmd - Yte).max()),
           "rmse_per_tracking_point": np.sqrt(np.mean(err.reshape(*err.shape[:2], -1, 3) ** 2, axis=(0, 1, 3))).round(5).tolist()}
    res["ratio"] = res["rmse_edmd_delay1"] / res["rmse_decoder"]
    print(json.dumps(res), flush=True)
    if args.save:
        model.save(args.save)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="arm only, fewer repeats")
    ap.add_argument("--cases", default="arm,grid")
    ap.add_argument("--thread-counts", default="1,2")
    ap.add_argument("--dtypes", default="float32,float64")
    ap.add_argument("--accuracy", metavar="DATA.npz",
                    help="instead of timing: train the thesis arm network on Y (n, T+1, 18), "
                         "U (n, T, 10) with an 80/20 split by trajectory and report 300-step "
                         "rollout errors vs linear EDMD (long: minutes to hours)")
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--n-steps", type=int, default=1)
    ap.add_argument("--n-delays", type=int, default=0)
    ap.add_argument("--activation", default="elu")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--eval-every", type=int, default=5)
    ap.add_argument("--budget-s", type=float, default=1e9, help="stop after this training time")
    ap.add_argument("--max-train", type=int, default=0, help="use only this many training trajectories")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--save", default=None)
    args = ap.parse_args()
    if args.accuracy:
        args.data = args.accuracy
        accuracy(args)
        return
    repeats = 3 if args.quick else 5
    for name in args.cases.split(","):
        for dtype in args.dtypes.split(","):
            for threads in (int(t) for t in args.thread_counts.split(",")):
                for S in ((1,) if name == "grid" else (1, 5)):
                    r = bench_case(name, dtype, threads, S, repeats if name == "arm" else 2)
                    print(json.dumps(r), flush=True)
                if args.quick:
                    break


if __name__ == "__main__":
    main()
