"""Sphinx configuration of the softkoop documentation site.

Build it with ``bash scripts/docs.sh`` (output: build/docs/html). That script stages this folder,
the results pages, the changelog and the executed notebooks into build/docs/src and runs Sphinx
there with warnings as errors; the API pages are generated below from the installed (or
PYTHONPATH) softkoop package, so a module that is added, moved or removed needs no edit here.
"""
from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

project = "softkoop"
author = "softkoop contributors"

extensions = [
    "myst_nb",                 # Markdown pages (MyST) and the executed notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",     # numpy-style docstrings
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
root_doc = "index"

# Notebooks are executed once by scripts/docs.sh (or taken from the test run) before Sphinx runs.
nb_execution_mode = "off"
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

autodoc_default_options = {"show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_preserve_defaults = True
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False

html_theme = "furo"
html_title = "softkoop"

# Application layer: what `softkoop run` and the CLI are made of, listed apart from the library.
_APPLICATION = ("softkoop.cli", "softkoop.commands", "softkoop.pipeline", "softkoop.grid_control",
                "softkoop.report", "softkoop.plots", "softkoop.tasks")


def _public_modules() -> list[str]:
    """Every importable public module of softkoop (no component starting with '_'), except a
    module whose package exports something else under the module's name (softkoop.data's
    ``generate`` function): that package's page documents the module's public names."""
    pkg = importlib.import_module("softkoop")
    names = ["softkoop"]
    for info in pkgutil.walk_packages(pkg.__path__, prefix="softkoop."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        parent, _, leaf = info.name.rpartition(".")
        if getattr(importlib.import_module(parent), leaf, None) is not importlib.import_module(info.name):
            continue
        names.append(info.name)
    return sorted(names)


def _is_application(name: str) -> bool:
    return any(name == a or name.startswith(a + ".") for a in _APPLICATION)


def _module_page(name: str) -> str:
    """The page of one module. The top-level package shows its docstring only (its names are
    documented in their modules); a subpackage documents its public names (``__all__``), and
    its submodules leave those out, so every object has one page and cross-references are
    unambiguous."""
    lines = [f"# `{name}`", "", "```{eval-rst}", f".. automodule:: {name}"]
    if name != "softkoop":
        lines.append("   :members:")
        parent_name, _, leaf = name.rpartition(".")
        if parent_name != "softkoop":
            parent = importlib.import_module(parent_name)
            shared = sorted(set(getattr(parent, "__all__", ())) & set(dir(importlib.import_module(name))))
            if shared:
                lines.append(f"   :exclude-members: {', '.join(shared)}")
    lines += ["```", ""]
    return "\n".join(lines)


def _write_api_pages(app) -> None:
    """api/<module>.md for every public module and api/index.md listing them by layer."""
    api = Path(app.srcdir) / "api"
    api.mkdir(exist_ok=True)
    modules = _public_modules()
    library = [m for m in modules if not _is_application(m)]
    application = [m for m in modules if _is_application(m)]
    for name in modules:
        page = api / f"{name}.md"
        text = _module_page(name)
        if not page.exists() or page.read_text() != text:   # unchanged pages keep their mtime
            page.write_text(text)
    index = ["# API reference", "",
             "Generated from the docstrings. Shapes are NumPy shapes; units are SI unless a "
             "parameter says otherwise.", ""]
    for caption, names in (("Library", library), ("Application", application)):
        if names:
            index += ["```{toctree}", f":caption: {caption}", ":maxdepth: 1", "", *names, "```", ""]
    text = "\n".join(index)
    if not (api / "index.md").exists() or (api / "index.md").read_text() != text:
        (api / "index.md").write_text(text)


_LITERAL = re.compile(r"(``.+?``|`[^`]+`)")


def _escape_bars(app, what, name, obj, options, lines) -> None:
    """The docstrings are written as plain text with |x| for absolute values and norms; in
    reStructuredText |x| would be a substitution reference, so bars outside literals are
    escaped."""
    for i, line in enumerate(lines):
        if "|" in line:
            parts = _LITERAL.split(line)
            lines[i] = "".join(p if k % 2 else p.replace("|", "\\|") for k, p in enumerate(parts))


def setup(app):
    app.connect("builder-inited", _write_api_pages)
    app.connect("autodoc-process-docstring", _escape_bars)
