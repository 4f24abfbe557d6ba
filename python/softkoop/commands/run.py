"""``softkoop run [CONFIG]``: the main job (see :mod:`softkoop.tasks`)."""

from __future__ import annotations

import sys
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="main job: simulate, identify (EDMD + deep), shape control on the physics plant, report",
        description="Simulate the soft arm, build a dataset, identify EDMD and deep Koopman models, "
        "drive the physics plant to the tip target and the C/S/U shapes with dense MPC, and "
        "write report.md, metrics.json and figures into the run directory. Without CONFIG "
        "the embedded default (configs/arm_csu.toml) is used.",
    )
    p.add_argument(
        "config", nargs="?", default=None, help="job TOML (default: embedded arm_csu.toml)"
    )
    p.add_argument("--out", default=None, help="run directory (default: runs/<config name>)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing run directory written by softkoop run (once the new run has finished)",
    )
    p.add_argument("--seed", type=int, default=None, help="override run.seed and the dataset seed")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from softkoop import tasks
    from softkoop.config import ConfigError
    from softkoop.tasks.run_dir import RunDirectoryExists

    try:
        cfg = tasks.load_config(args.config, seed=args.seed)
    except (ConfigError, FileNotFoundError) as exc:
        print(f"softkoop run: {exc}", file=sys.stderr)
        return 2
    out = args.out or str(Path("runs") / cfg["run"]["name"])
    try:
        result = tasks.run(cfg, out, force=args.force, progress=not args.quiet)
    except (ConfigError, RunDirectoryExists) as exc:
        print(f"softkoop run: {exc}", file=sys.stderr)
        return 2
    m = result.metrics
    print(
        f"softkoop run: wrote {result.path}/report.md, metrics.json and figures/ in {m['wall_s']:.1f} s"
    )
    for name in m.get("models", []):
        mm = m.get(name, {})
        parts = []
        for letter, sc in mm.get("shape_control", {}).items():
            w = sc.get("worst_rmse_m")
            parts.append(f"{letter} worst RMSE {'n/a' if w is None else f'{w * 1e3:.2f} mm'}")
        tip = mm.get("tip")
        if tip:
            t1 = tip.get("time_to_1cm_s")
            parts.append(
                f"tip final {tip['final_error_m'] * 1e3:.2f} mm, within 1 cm after "
                f"{'never' if t1 is None else f'{t1:.2f} s'}"
            )
        print(f"  {name}: " + "; ".join(parts))
    return 0
