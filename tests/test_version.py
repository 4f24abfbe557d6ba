"""One version for the package, its metadata and the compiled core (pyproject.toml is the source;
CMake reads it or gets it from scikit-build-core)."""

from __future__ import annotations

import importlib.metadata
import tomllib
from pathlib import Path

import pytest

import softkoop
from softkoop import _core

PACKAGE_DIR = Path(softkoop.__file__).resolve().parent
PYPROJECT = PACKAGE_DIR.parent.parent / "pyproject.toml"


def _installed_copy() -> importlib.metadata.Distribution | None:
    """The installed distribution if it is the very copy under test, else None."""
    try:
        dist = importlib.metadata.distribution("softkoop")
    except importlib.metadata.PackageNotFoundError:
        return None
    return dist if Path(str(dist.locate_file("softkoop"))).resolve() == PACKAGE_DIR else None


def test_version_is_the_compiled_cores():
    assert isinstance(softkoop.__version__, str) and softkoop.__version__
    assert softkoop.__version__ == _core.__version__


def test_version_is_the_metadatas_when_installed():
    dist = _installed_copy()
    if dist is None:
        pytest.skip("the package under test is an in-tree checkout, not the installed copy")
    assert softkoop.__version__ == importlib.metadata.version("softkoop") == dist.version


def test_version_is_pyprojects_in_a_checkout():
    if _installed_copy() is not None or not PYPROJECT.is_file():
        pytest.skip("the package under test is the installed copy")
    with PYPROJECT.open("rb") as f:
        assert softkoop.__version__ == tomllib.load(f)["project"]["version"]
