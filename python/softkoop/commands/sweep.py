"""``softkoop sweep SPEC.toml [--scheduler ADDRESS] [--out DIR]``: a parameter grid on Dask."""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="run a parameter grid as Dask tasks (resumable)",
        description="Run every point of a sweep spec's grid as a Dask task, one run directory each; "
        "re-running skips finished points. Writes results.csv and summary.png (see softkoop.sweep).",
    )
    p.add_argument("spec", metavar="SPEC", help="sweep TOML ([sweep] task, [base], [grid])")
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="output directory (default: sweep.out of the spec)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="address of an existing Dask scheduler (default: start a LocalCluster)",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="LocalCluster worker processes (default: CPUs)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)


def _sweep(args) -> int:
    from softkoop.config import ConfigError
    from softkoop.sweep import run_sweep

    try:
        res = run_sweep(
            args.spec,
            args.out,
            scheduler=args.scheduler,
            n_workers=args.workers,
            progress=not args.no_progress,
        )
    except (ConfigError, FileNotFoundError, OSError, ValueError) as exc:
        print(f"softkoop sweep: error: {exc}", file=sys.stderr)
        return 2
    print(
        json.dumps(
            {
                "out": str(res.out),
                "runs": len(res.rows),
                "ran": res.ran,
                "skipped": res.skipped,
                "failed": res.failed,
                "table": str(res.table),
                "plot": str(res.plot) if res.plot else None,
                "wall_s": round(res.wall_s, 3),
            }
        )
    )
    return 1 if res.failed else 0
