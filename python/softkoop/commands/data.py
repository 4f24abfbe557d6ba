"""``softkoop data generate CONFIG --out DIR`` and ``softkoop data info DIR``."""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "data",
        help="generate and inspect identification datasets",
        description="Generate and inspect identification datasets (see docs/datasets.md).",
    )
    sub = p.add_subparsers(dest="data_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])

    g = sub.add_parser(
        "generate",
        help="simulate trajectories into a chunked, resumable dataset",
        description="Generate (or resume) a dataset from a TOML config. Re-running the same "
        "command after an interruption skips committed chunks; a changed config "
        "is refused.",
    )
    g.add_argument("config", metavar="CONFIG", help="dataset TOML (e.g. configs/data_edmd.toml)")
    g.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output directory (new, empty, or a run to resume)",
    )
    g.add_argument("--seed", type=int, default=None, help="override dataset.seed (the root seed)")
    g.add_argument(
        "--threads", type=int, default=None, help="simulator threads per chunk (default: all cores)"
    )
    g.add_argument(
        "--dask", action="store_true", help="run chunks as tasks on a local Dask cluster"
    )
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run chunks on an existing Dask scheduler (workers must see --out)",
    )
    g.add_argument(
        "--workers", type=int, default=None, help="LocalCluster workers with --dask (default: CPUs)"
    )
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.set_defaults(func=_generate)

    i = sub.add_parser(
        "info",
        help="summarise a dataset directory",
        description="Print a dataset's metadata and completeness.",
    )
    i.add_argument("dir", metavar="DIR")
    i.add_argument("--verify", action="store_true", help="re-read every chunk and check its CRC-32")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.set_defaults(func=_info)


def _generate(args) -> int:
    from softkoop.config import ConfigError
    from softkoop.data import DatasetMismatchError, generate, load_dataset_config
    from softkoop.data.cluster import dask_client

    try:
        cfg = load_dataset_config(args.config, seed=args.seed)
        if args.dask or args.scheduler:
            with dask_client(args.scheduler, n_workers=args.workers) as client:
                report = generate(
                    cfg,
                    args.out,
                    client=client,
                    threads=args.threads,
                    progress=not args.no_progress,
                )
        else:
            report = generate(cfg, args.out, threads=args.threads, progress=not args.no_progress)
    except (ConfigError, DatasetMismatchError, FileNotFoundError, OSError, ValueError) as exc:
        print(f"softkoop data generate: error: {exc}", file=sys.stderr)
        return 2
    print(
        json.dumps(
            {
                "path": str(report.path),
                "n_trajectories": report.n_trajectories,
                "n_chunks": report.n_chunks,
                "chunks_skipped": report.chunks_skipped,
                "chunks_generated": report.chunks_generated,
                "wall_s": round(report.wall_s, 3),
            }
        )
    )
    return 0


def _info(args) -> int:
    from softkoop.data import IncompleteDatasetError, open_dataset

    try:
        ds = open_dataset(args.dir, allow_partial=True)
    except IncompleteDatasetError as exc:  # killed before its arrays existed: partial, resumable
        print(f"softkoop data info: {exc}", file=sys.stderr)
        return 3
    except (FileNotFoundError, ValueError) as exc:
        print(f"softkoop data info: error: {exc}", file=sys.stderr)
        return 2
    info = ds.info()
    if args.verify:
        info["corrupt_chunks"] = ds.verify()
    if args.json:
        print(json.dumps(info, indent=1))
    else:
        width = max(len(k) for k in info)
        for k, v in info.items():
            print(f"{k:<{width}}  {v}")
    if args.verify and info["corrupt_chunks"]:
        return 1
    return 0 if info["complete"] else 3
