"""`--record` for the benchmark scripts: append every JSON line a script prints to
benchmarks/results/<script>.jsonl, prefixed with when, where and from which commit it was measured.

The results pages (benchmarks/RESULTS.md, benchmarks/results/*.md) quote figures from those files;
the prefix fields let a reader tell which machine and which source produced each line:

* ``measured``: UTC date and time of the line;
* ``machine_id``: CPU model name (from /proc/cpuinfo when readable) and logical core count;
* ``commit``: ``git rev-parse --short=12 HEAD`` of the checkout, with ``+dirty`` when the work
  tree has uncommitted changes;
* ``source_note``: the script's command line.

Usage in a script::

    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args(argv)
    if args.record:
        _record.tee_json_lines(__file__)
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

HELP = "also append every JSON line to benchmarks/results/<script>.jsonl with commit and machine"
RESULTS_DIR = Path(__file__).resolve().parent / "results"


def cpu_model() -> str:
    """CPU model name with its family and model numbers from /proc/cpuinfo (virtual machines
    often show only "AMD EPYC", which spans several generations), else platform's
    processor/machine."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("model name", "cpu family", "model") and key not in fields:
                fields[key] = value.strip()
            if not line.strip() and fields:
                break  # the first processor's block is enough
    except OSError:
        pass
    if "model name" not in fields:
        return platform.processor() or platform.machine()
    family = (
        f" (family {fields['cpu family']} model {fields['model']})"
        if "cpu family" in fields
        else ""
    )
    return fields["model name"] + family


def commit() -> str:
    """Short hash of the checkout's HEAD, '+dirty' appended when the tree has changes; 'unknown'
    outside a git checkout."""
    repo = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


class _JsonLineTee:
    """A text stream that passes everything to `stream` and appends each complete line that
    starts with '{' to `path`, with the record prefix merged in front of its fields."""

    def __init__(self, stream, path: Path, prefix: dict):
        self._stream, self._path, self._prefix, self._pending = stream, path, prefix, ""

    def write(self, text: str) -> int:
        self._stream.write(text)
        self._pending += text
        *complete, self._pending = self._pending.split("\n")
        for line in complete:
            if line.startswith("{"):
                fields = json.loads(line)
                stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
                with self._path.open("a") as f:
                    f.write(json.dumps({"measured": stamp, **self._prefix, **fields}) + "\n")
        return len(text)

    def flush(self) -> None:
        self._stream.flush()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def tee_json_lines(script_file: str) -> Path:
    """From now on, append each JSON line printed to stdout to results/<script>.jsonl (the
    script's file name without .py). Returns that path."""
    path = RESULTS_DIR / (Path(script_file).stem + ".jsonl")
    prefix = {
        "machine_id": f"{cpu_model()}, {os.cpu_count()} cores",
        "commit": commit(),
        "source_note": " ".join([Path(script_file).name, *sys.argv[1:]]),
    }
    sys.stdout = _JsonLineTee(sys.stdout, path, prefix)
    return path
