"""The command line: version, help, discovery of subcommands."""

import subprocess
import sys

import softkoop
from softkoop.cli import build_parser, main


def test_version_flag(capsys):
    try:
        main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert softkoop.__version__ in capsys.readouterr().out


def test_python_dash_m_help():
    out = subprocess.run(
        [sys.executable, "-m", "softkoop", "--help"], capture_output=True, text=True, check=True
    )
    assert "usage: softkoop" in out.stdout


def test_every_subcommand_has_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        assert p.format_help().startswith("usage:"), name
