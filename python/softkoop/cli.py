"""Command-line interface: ``softkoop <command> ...``.

Subcommands live in :mod:`softkoop.commands`, one module per command, each defining
``register(subparsers)`` that adds its parser and sets ``func``. They are discovered
automatically, so a new command is a new file there and nothing else.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import Sequence

import softkoop


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="softkoop",
        description="Cosserat-rod soft robots: simulate, identify Koopman models, control shape.",
    )
    parser.add_argument("--version", action="version", version=f"softkoop {softkoop.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import softkoop.commands as commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"softkoop.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("softkoop: interrupted", file=sys.stderr)
        return 130
