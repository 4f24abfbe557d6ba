"""The plot of benchmarks/results/implicit.md from the last run in implicit.jsonl.

Three panels: the arm's tracking error against dt and against wall time (explicit and implicit),
and the steel cantilever's wall_ratio (explicit wall at its largest stable dt / implicit wall)
against dt with the 10x target. The last run is the lines of the last commit in the file.
Run:
    PYTHONPATH=python python benchmarks/plot_implicit.py [--jsonl FILE] [--out FILE.png]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def last_run(path: Path) -> list[dict]:
    """The lines of the last commit that appears in `path`."""
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    last = rows[-1]["commit"]
    return [r for r in rows if r["commit"] == last]


def plot(rows: list[dict], out: Path) -> None:
    fig, (ax_dt, ax_wall, ax_ratio) = plt.subplots(1, 3, figsize=(13, 3.8))
    arm = [r for r in rows if r["case"] == "arm"]
    for integrator, style in (("explicit", "s--"), ("implicit", "o-")):
        pts = sorted(
            (r["dt"], r["tip_err_m"], r["wall_s"]) for r in arm if r["integrator"] == integrator
        )
        if not pts:
            continue
        dt, err, wall = zip(*pts)
        ax_dt.loglog(dt, err, style, label=integrator)
        ax_wall.loglog(wall, err, style, label=integrator)
        for d, e, w in pts:
            ax_wall.annotate(
                f"{d:g}", (w, e), fontsize=7, xytext=(3, 3), textcoords="offset points"
            )
    ax_dt.set(xlabel="dt [s]", ylabel="arm tip error [m]", title="soft arm, u = 0.3, 0.2 s")
    ax_wall.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax_wall.set(xlabel="wall [s] (labels: dt)", ylabel="arm tip error [m]", title="error vs work")
    for n_e, style in ((20, "o-"), (80, "s-")):
        pts = sorted(
            (r["dt"], r["wall_ratio"])
            for r in rows
            if r["case"] == "cantilever"
            and r["integrator"] == "implicit"
            and r["n_elements"] == n_e
        )
        if pts:
            ax_ratio.semilogx(*zip(*pts), style, label=f"n_e = {n_e}")
    ax_ratio.axhline(10.0, color="grey", ls=":", label="target 10x")
    ax_ratio.set(
        xlabel="implicit dt [s]",
        ylabel="wall ratio (explicit / implicit)",
        title="steel cantilever, 2 s",
    )
    for ax in (ax_dt, ax_wall, ax_ratio):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(
        f"implicit midpoint vs explicit PositionVerlet (commit {rows[-1]['commit']})", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jsonl", default=str(RESULTS / "implicit.jsonl"))
    ap.add_argument("--out", default=str(RESULTS / "implicit.png"))
    args = ap.parse_args(argv)
    plot(last_run(Path(args.jsonl)), Path(args.out))


if __name__ == "__main__":
    main()
