"""The arm's tip equilibrium: its unstable mode, and whether the task-agnostic data visit it.

Plant analysis only (never inside a controller). The tip reference is a planar equilibrium at
azimuth φ (``softkoop.tasks.robustness_references.arm_references``). In the bending plane's own
frame (φ = 0, inputs on the binormal muscles only) a hold of β·v* (v* the planar values of the
shot inputs) on a damped copy (damping 2.5) stays exactly planar and settles to the planar
equilibrium; its state is then handed to the plant itself (its own damping), a 1e-6 push on the
normal muscles over 5 samples breaks the planar symmetry, and the out-of-plane deviation of the
tracking points is fitted by an exponential (growth rate [1/s]; the sign changes of the tip's
deviation over the fit tell a divergence from a flutter;
``softkoop.tasks.out_of_plane_growth``). ``--candidates``: the rates of every exact planar
equilibrium with the tip at the set point, the distribution the reference generation picks the
slowest of (``softkoop.tasks.stable_tip``). The data check: the closest sample
of the task-agnostic open-loop data to the reference (max tracking-point distance, and the tip
alone), and the kinematic coordinates of the reference that lie outside the data's range.

    PYTHONPATH=python python3 benchmarks/tip_unstable_mode.py --seed 0
    PYTHONPATH=python python3 benchmarks/tip_unstable_mode.py --seed 0 --candidates
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np

from softkoop.kinematics import KinematicChains
from softkoop.tasks.out_of_plane_growth import out_of_plane_growth
from softkoop.tasks.robustness_models import IdentificationSettings, identification_data
from softkoop.tasks.robustness_references import TIP_TARGET, arm_references
from softkoop.tasks.robustness_scenarios import plant_model
from softkoop.tasks.stable_tip import stable_tip_reference


def growth_rate(model, planar_inputs, *, push=1e-6, max_s=3.0):
    """Out-of-plane growth rate [1/s] of the planar equilibrium of ``planar_inputs`` (m,), the
    sign changes of the tip's out-of-plane deviation over the fitted window (0: a divergence,
    not a flutter) and the equilibrium's tip (3,) [m]."""
    m = planar_inputs.size
    g = out_of_plane_growth(model, planar_inputs[m // 2 :], push=push, max_s=max_s)
    return g.growth_per_s, g.sign_changes, g.positions[-1]


def candidate_rates(model, seed: int) -> dict:
    """The distribution of the out-of-plane growth rates over the tip's exact planar equilibria
    of ``seed`` (the candidates the reference generation ranks) and the chosen one's."""
    held = stable_tip_reference(model, TIP_TARGET, seeds=(seed,), threads=2)
    rates = np.array([c["growth_per_s"] for c in held.candidates])
    flutter = np.array([c["sign_changes"] > 1 for c in held.candidates])  # one: the push
    return {
        "experiment": "tip_candidate_growth",
        "seed": seed,
        "n_candidates": held.n_candidates,
        "n_stable": held.n_stable,
        "chosen_growth_per_s": held.growth_per_s,
        "chosen_max_abs_input": float(np.abs(held.inputs).max()),
        "growth_quantiles_per_s": np.round(
            np.quantile(rates, [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0]), 2
        ).tolist(),
        "chosen_sign_changes": held.candidates[held.chosen]["sign_changes"],
        "n_flutter": int(flutter.sum()),
        "flutter_growth_range_per_s": (
            np.round([rates[flutter].min(), rates[flutter].max()], 2).tolist()
            if flutter.any()
            else None
        ),
        "divergence_growth_range_per_s": (
            np.round([rates[~flutter].min(), rates[~flutter].max()], 2).tolist()
            if (~flutter).any()
            else None
        ),
        "growth_per_s": np.round(rates, 2).tolist(),
        "max_abs_input": np.round([c["max_abs_input"] for c in held.candidates], 3).tolist(),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--betas", type=float, nargs="+", default=[0.2, 0.3, 0.4, 0.6, 0.8, 1.0])
    ap.add_argument(
        "--candidates",
        action="store_true",
        help="only the growth rates of every candidate equilibrium of the seed",
    )
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    model = plant_model("arm")
    if args.candidates:
        print(json.dumps(candidate_rates(model, args.seed)), flush=True)
        return 0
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
