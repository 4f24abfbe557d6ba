"""Stage the documentation sources for Sphinx (run by scripts/docs.sh).

build/docs/src receives docs/ (guides, theory, conf.py), the results pages
(benchmarks/RESULTS.md and benchmarks/results/*.md, under results/), CHANGELOG.md and the five
notebooks with their outputs. A notebook is executed here unless an executed copy of the same
source is found in --executed (the test suite writes those when SOFTKOOP_EXECUTED_NOTEBOOKS is
set: tests/test_notebooks.py), so CI runs each notebook once. Copies are matched to their source
by the SHA-256 of the source notebook, stored in the copy's metadata under "softkoop".
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DIGEST_KEY = "softkoop"  # metadata[DIGEST_KEY]["source_sha256"] of an executed copy


def source_digest(path: Path) -> str:
    """SHA-256 of a source notebook's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _stage_pages(src: Path) -> None:
    shutil.copytree(ROOT / "docs", src, ignore=shutil.ignore_patterns("_build", "__pycache__"))
    results = src / "results"
    results.mkdir()
    shutil.copy2(ROOT / "benchmarks" / "RESULTS.md", results / "RESULTS.md")
    areas = sorted((ROOT / "benchmarks" / "results").glob("*.md"))
    for page in areas:
        shutil.copy2(page, results / page.name)
    for figure in sorted((ROOT / "benchmarks" / "results").glob("*.png")):  # the pages' plots
        shutil.copy2(figure, results / figure.name)
    toc = [
        "# Measured results",
        "",
        "The summary page, then one page per area (setup, command, tables, caveats). The raw "
        "JSON lines behind them are in `benchmarks/results/*.jsonl`.",
        "",
        "```{toctree}",
        ":maxdepth: 1",
        "",
        "RESULTS",
        *[p.stem for p in areas],
        "```",
        "",
    ]
    (results / "index.md").write_text("\n".join(toc))
    shutil.copy2(ROOT / "CHANGELOG.md", src / "changelog.md")


def _execute(path: Path, timeout: int):
    import nbclient
    import nbformat

    nb = nbformat.read(path, as_version=4)
    with tempfile.TemporaryDirectory() as work:
        client = nbclient.NotebookClient(
            nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": work}}
        )
        client.execute()
    return nb


def _stage_notebooks(out: Path, executed: Path | None, timeout: int) -> None:
    import nbformat

    out.mkdir()
    # Figures inline (PNG in the outputs), whatever backend the caller's environment names.
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        digest = source_digest(path)
        copy = executed / path.name if executed else None
        if copy is not None and copy.exists():
            nb = nbformat.read(copy, as_version=4)
            if nb.metadata.get(DIGEST_KEY, {}).get("source_sha256") == digest:
                nbformat.write(nb, out / path.name)
                print(f"[docs] {path.name}: executed copy from {executed}", flush=True)
                continue
        t0 = time.perf_counter()
        nb = _execute(path, timeout)
        nb.metadata[DIGEST_KEY] = {"source_sha256": digest}
        nbformat.write(nb, out / path.name)
        print(f"[docs] {path.name}: executed in {time.perf_counter() - t0:.0f} s", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--out",
        type=Path,
        default=ROOT / "build" / "docs" / "src",
        help="staging folder (replaced)",
    )
    ap.add_argument(
        "--executed",
        type=Path,
        default=None,
        help="folder of executed notebook copies to reuse (default: "
        "$SOFTKOOP_EXECUTED_NOTEBOOKS if set)",
    )
    ap.add_argument("--timeout", type=int, default=600, help="seconds per notebook cell")
    args = ap.parse_args(argv)
    executed = args.executed or (
        Path(os.environ["SOFTKOOP_EXECUTED_NOTEBOOKS"])
        if os.environ.get("SOFTKOOP_EXECUTED_NOTEBOOKS")
        else None
    )
    if args.out.exists():
        shutil.rmtree(args.out)
    _stage_pages(args.out)
    _stage_notebooks(args.out / "notebooks", executed, args.timeout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
