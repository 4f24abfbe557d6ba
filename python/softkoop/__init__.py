"""softkoop: model, identify and control soft robots made of Cosserat rods.

The compiled core lives in :mod:`softkoop._core`; this package adds the Pythonic layer
(argument normalisation, I/O, plots, the CLI). Heavy submodules are imported lazily so that
``import softkoop`` stays fast and a partial build still imports.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import tomllib
from pathlib import Path

try:
    from softkoop._core import (  # noqa: F401  (re-exported exception types)
        Interrupted,
        NotPositiveDefiniteError,
        SimulationDiverged,
        SolverError,
    )
    from softkoop._core import __version__ as _core_version
    from softkoop._core import isa as _core_isa
    from softkoop._core.rod import element_split as _core_element_split
except ImportError as exc:  # e.g. PYTHONPATH=python without an in-tree build: only the stubs exist
    raise ImportError(
        f"softkoop's compiled core (softkoop._core) could not be imported from {__path__[0]}: {exc}. "
        "Install the package (`bash scripts/setup.sh` or `pip install .`) or build it in place "
        "(`scripts/dev_build.sh`)."
    ) from exc


def _package_version() -> str:
    """The version of this copy of the package: its installed distribution's metadata, or, for
    an in-tree checkout that is not the installed copy (``PYTHONPATH=python``), the version in
    the checkout's pyproject.toml; the compiled core's as a last resort."""
    here = Path(__file__).resolve().parent
    try:
        dist = importlib.metadata.distribution("softkoop")
        if Path(str(dist.locate_file("softkoop"))).resolve() == here:
            return dist.version
    except importlib.metadata.PackageNotFoundError:
        pass
    pyproject = here.parent.parent / "pyproject.toml"
    if pyproject.is_file():
        with pyproject.open("rb") as f:
            return tomllib.load(f)["project"]["version"]
    return _core_version


__version__ = _package_version()
if _core_version != __version__:  # a stale in-place build would silently mix versions
    raise ImportError(
        f"softkoop._core is version {_core_version} but the Python package is {__version__}; "
        "rebuild with `pip install .` or scripts/dev_build.sh"
    )

# The kernels' ISA caps are read once, here: a bad SOFTKOOP_ISA, SOFTKOOP_ROD_ISA or
# SOFTKOOP_DEEP_ISA value raises ValueError (naming the variable) at import, not mid-run.
for _family in ("rod", "deep", "gram"):
    _core_isa(_family)
del _family
# Likewise SOFTKOOP_ROD_SPLIT (one rod's step over two threads, softkoop.rod.set_element_split).
_core_element_split()

# Public names -> the submodule that defines them (imported on first access).
_LAZY = {
    "linalg": "softkoop.linalg",
    "rod": "softkoop.rod",
    "elastica": "softkoop.elastica",
    "data": "softkoop.data",
    "LinearModel": "softkoop.linear_model",
    "EDMD": "softkoop.edmd",
    "OnlineEDMD": "softkoop.edmd",
    "BilinearEDMD": "softkoop.bilinear",
    "BilinearModel": "softkoop.bilinear",
    "KinematicEDMD": "softkoop.kinematic_model",
    "KinematicModel": "softkoop.kinematic_model",
    "check_model": "softkoop.model_protocol",
    "DeepKoopman": "softkoop.deep",
    "DenseMPC": "softkoop.control",
    "SparseMPC": "softkoop.control",
    "lqr": "softkoop.control",
    "LQRTracker": "softkoop.control",
    "KalmanFilter": "softkoop.estimation",
    "TargetCalculator": "softkoop.target",
    "OffsetFreeMPC": "softkoop.offset_free",
    "RTIMPC": "softkoop.rti",
    "sweep": "softkoop.sweep",
    "shapes": "softkoop.shapes",
    "references": "softkoop.references",
}


def __getattr__(name: str):
    target = _LAZY.get(name)
    if target is None:
        raise AttributeError(f"module 'softkoop' has no attribute {name!r}")
    module = importlib.import_module(target)
    value = module if target.rsplit(".", 1)[-1] == name else getattr(module, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + list(_LAZY))


__all__ = [
    "__version__",
    "SimulationDiverged",
    "SolverError",
    "NotPositiveDefiniteError",
    "Interrupted",
    *_LAZY,
]
