"""The arm's tip equilibrium: its unstable mode, and whether the task-agnostic data visit it.

Plant analysis only (never inside a controller). The tip reference is a planar equilibrium at
azimuth φ (``softkoop.tasks.robustness_references.arm_references``). In the bending plane's own
frame (φ = 0, inputs on the binormal muscles only) a hold of β·v* (v* the planar values of the
shot inputs) on a damped copy (damping 2.5) stays exactly planar and settles to the planar
equilibrium; its state is then handed to the plant itself (its own damping), a 1e-6 push on the
normal muscles over 5 samples breaks the planar symmetry, and the out-of-plane deviation of the
tracking points is fitted by an exponential (growth rate [1/s]; the sign changes of the tip's
deviation over the fit tell a divergence from a flutter). The data check: the closest sample
of the task-agnostic open-loop data to the reference (max tracking-point distance, and the tip
alone), and the kinematic coordinates of the reference that lie outside the data's range.

    PYTHONPATH=python python3 benchmarks/tip_unstable_mode.py --seed 0
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np

from softkoop.kinematics import KinematicChains
from softkoop.tasks.robustness_models import IdentificationSettings, identification_data
from softkoop.tasks.robustness_references import TIP_TARGET, arm_references
from softkoop.tasks.robustness_scenarios import plant_model


def _hand_over(src, dst, n_rods):
    """Copy the running state of simulator ``src`` into ``dst`` (every rod)."""
    old, new = src._system, dst._system
    for r in range(n_rods):
        for view in ("position", "velocity", "omega", "director"):
            getattr(new, view)(r)[...] = getattr(old, view)(r)
    new.time = old.time


def growth_rate(model, planar_inputs, *, push=1e-6, max_s=3.0):
    """Out-of-plane growth rate [1/s] of the planar equilibrium of ``planar_inputs`` (m,), the
    sign changes of the tip's out-of-plane deviation over the fitted window (0: a divergence,
    not a flutter) and the equilibrium's tip (3,) [m]."""
    dt = float(model.sample_dt)
    damped = model.with_overrides(damping_constant=2.5).simulator()
    damped.reset()
    for _ in range(800):
        y = np.array(damped.step_sample(planar_inputs))
    P0 = y.reshape(-1, 3)
    sim = model.simulator()
    sim.reset()
    _hand_over(damped, sim, model.n_rods)
    m = planar_inputs.size
    kick = np.r_[np.ones(m // 2), np.zeros(m - m // 2)]  # the normal muscles: out of the plane
    dev, side = [], []
    for k in range(int(max_s / dt)):
        Y = np.array(sim.step_sample(planar_inputs + (push * kick if k < 5 else 0.0)))
        off = Y.reshape(-1, 3)[:, 1] - P0[:, 1]
        dev.append(np.abs(off).max())
        side.append(off[-1])
        if dev[-1] > 1e-2:
            break
    dev, t = np.array(dev), dt * (1 + np.arange(len(dev)))
    fit = np.where((dev > 2e-7) & (dev < 5e-3))[0]
    fit = fit[fit >= 8]
    if len(fit) > 5:
        rate = float(np.polyfit(t[fit], np.log(dev[fit]), 1)[0])
    else:  # no clean exponential window: the mean rate over the record's tail
        tail = slice(len(dev) // 3, None)
        rate = float(np.polyfit(t[tail], np.log(np.maximum(dev[tail], 1e-30)), 1)[0])
    s = np.asarray(side)[fit if len(fit) > 5 else slice(None)]
    return rate, int(np.sum(np.diff(np.sign(s)) != 0)), P0[-1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--betas", type=float, nargs="+", default=[0.2, 0.3, 0.4, 0.6, 0.8, 1.0])
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    model = plant_model("arm")
    refs = arm_references(model, ["tip"], args.seed, 2)
    u_star, r = refs.shot_inputs["tip"], refs.reference["tip"]
    phi = float(np.arctan2(TIP_TARGET[1], TIP_TARGET[0]))
    v = u_star[model.n_inputs // 2 :] / np.cos(phi)  # the planar values of the shot inputs
    for beta in args.betas:
        rate, flips, tip = growth_rate(model, np.r_[np.zeros(v.size), beta * v])
        print(
            json.dumps(
                {
                    "experiment": "tip_unstable_mode",
                    "seed": args.seed,
                    "beta": beta,
                    "growth_per_s": rate,
                    "sign_changes": flips,
                    "planar_tip_m": tip.tolist(),
                }
            ),
            flush=True,
        )
    Y, _ = identification_data(model, args.seed, IdentificationSettings(), 2)
    Yc = np.concatenate(Y)
    P = Yc.reshape(len(Yc), -1, 3)
    chains = KinematicChains.from_rod_model(model, Y)
    q, qr = chains.encode(Yc), chains.encode(r)
    outside = [int(i) for i in np.where((qr < q.min(0)) | (qr > q.max(0)))[0]]
    print(
        json.dumps(
            {
                "experiment": "tip_data_coverage",
                "seed": args.seed,
                "closest_shape_m": float(
                    np.linalg.norm(P - r.reshape(-1, 3)[None], axis=2).max(1).min()
                ),
                "closest_tip_m": float(np.linalg.norm(P[:, -1] - TIP_TARGET, axis=1).min()),
                "q_outside_data_range": outside,
                "q_reference": np.round(qr, 3).tolist(),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
