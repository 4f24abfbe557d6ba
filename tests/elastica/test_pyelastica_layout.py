"""PyElastica 1.0.0's module layout and names under softkoop.elastica: submodule imports work,
every PyElastica name is either implemented or raises NotImplementedError naming it and the
docs' supported list, and a stepper from the other package fails with a clear error."""

import importlib
import pathlib
import pkgutil
import re
import types

import numpy as np
import pytest

import softkoop.elastica as sk
from helpers.elastica_scripts import simulator_class, small_rod

elastica = pytest.importorskip("elastica")

DOCS = pathlib.Path(__file__).resolve().parents[2] / "docs" / "elastica.md"
SUBMODULES = (
    "external_forces",
    "boundary_conditions",
    "joint",
    "timestepper",
    "timestepper.symplectic_steppers",
    "utils",
    "typing",
    "callback_functions",
    "dissipation",
    "modules",
    "contact_forces",
    "surface",
    "rigidbody",
    "restart",
    "rod.cosserat_rod",
    "rod.rod_base",
)
# Names PyElastica's modules import from elsewhere (typing helpers, numba, scipy, ...): not
# PyElastica API.
_FOREIGN = {
    "ABC",
    "Any",
    "BSpline",
    "Callable",
    "Generator",
    "Generic",
    "Iterable",
    "Iterator",
    "groupby",
    "Literal",
    "NDArray",
    "Optional",
    "Protocol",
    "S",
    "S1",
    "S2",
    "Self",
    "T",
    "TYPE_CHECKING",
    "Type",
    "TypeAlias",
    "TypeVar",
    "abstractmethod",
    "annotations",
    "defaultdict",
    "finfo",
    "float64",
    "islice",
    "njit",
    "tqdm",
    "zip_longest",
    "npt",
    "np",
    "functools",
}


def _public_names(module):
    """PyElastica API names of ``module``; the type aliases its modules re-import from
    ``elastica.typing`` are checked with that module."""
    typing_names = set() if module.__name__ == "elastica.typing" else set(vars(elastica.typing))
    return sorted(
        n
        for n, v in vars(module).items()
        if not n.startswith("_")
        and n not in _FOREIGN
        and n not in typing_names
        and not isinstance(v, types.ModuleType)
    )


def _check_name(module, name, where):
    """The name resolves (implemented) or raises NotImplementedError naming it and the docs."""
    try:
        getattr(module, name)
    except NotImplementedError as exc:
        assert name in str(exc) and "docs/elastica.md" in str(exc), (where, str(exc))
        return False
    return True


@pytest.mark.parametrize("sub", SUBMODULES)
def test_submodule_names_exist_or_raise(sub):
    ours = importlib.import_module(f"softkoop.elastica.{sub}")
    theirs = importlib.import_module(f"elastica.{sub}")
    names = _public_names(theirs)
    assert names
    for name in names:
        _check_name(ours, name, sub)
    with pytest.raises(AttributeError):
        _ = ours.surely_not_a_pyelastica_name


def test_submodule_imports_as_scripts_write_them():
    from softkoop.elastica.boundary_conditions import OneEndFixedBC
    from softkoop.elastica.external_forces import GravityForces, NoForces
    from softkoop.elastica.joint import FixedJoint
    from softkoop.elastica.timestepper import extend_stepper_interface, integrate
    from softkoop.elastica.timestepper.symplectic_steppers import PositionVerlet
    from softkoop.elastica.typing import RodType, SystemType
    from softkoop.elastica.utils import MaxDimension, Tolerance, _bspline

    assert GravityForces is sk.GravityForces and NoForces is sk.NoForces
    assert OneEndFixedBC is sk.OneEndFixedBC and FixedJoint is sk.FixedJoint
    assert PositionVerlet is sk.PositionVerlet and integrate is sk.integrate
    assert extend_stepper_interface is sk.extend_stepper_interface
    import elastica.typing as et
    import elastica.utils as eu

    assert (RodType, SystemType) == (et.RodType, et.SystemType)
    assert MaxDimension.value() == eu.MaxDimension.value()
    assert (Tolerance.atol(), Tolerance.rtol()) == (eu.Tolerance.atol(), eu.Tolerance.rtol())
    coeffs = np.array([3.4e-3, 4.8e-3, 5.7e-3, 2.8e-3, 3.0e-3, 3.5e-3])
    s = np.linspace(0.0, 2.0, 41)
    ours, theirs = _bspline(coeffs, 2.0), eu._bspline(coeffs, 2.0)
    np.testing.assert_array_equal(ours[0](s), theirs[0](s))
    np.testing.assert_array_equal(ours[1], theirs[1])


def test_user_classes_derived_from_submodule_bases_run():
    from softkoop.elastica.callback_functions import CallBackBaseClass
    from softkoop.elastica.external_forces import NoForces
    from softkoop.elastica.modules import BaseSystemCollection, CallBacks, Forcing
    from softkoop.elastica.typing import RodType

    class Push(NoForces):
        def apply_forces(self, system: RodType, time=np.float64(0.0)):
            system.external_forces[0, -1] += 1e-3

    class Last(CallBackBaseClass):
        def __init__(self, store):
            self.step_skip, self.store = 10, store

        def make_callback(self, system, time, current_step):
            self.store.append(system.position_collection[0, -1])

    class Sim(BaseSystemCollection, Forcing, CallBacks):
        pass

    sim, store = Sim(), []
    rod = small_rod(sk)
    sim.append(rod)
    with pytest.warns(sk.SlowPathWarning):
        sim.add_forcing_to(rod).using(Push)
        sim.collect_diagnostics(rod).using(Last, store=store)
        sim.finalize()
    sk.integrate(sk.PositionVerlet(), sim, 1e-3, 20, progress_bar=False)
    assert len(store) == 3 and store[-1] > store[0]


def test_top_level_names_exist_or_raise():
    for name in _public_names(elastica):
        _check_name(sk, name, "elastica")


def test_rod_members_exist_or_raise():
    rod = small_rod(sk)
    ref = small_rod(elastica)
    names = {n for n in dir(ref) if not n.startswith("_")}
    missing = []
    for name in sorted(names):
        if not _check_name(rod, name, "CosseratRod"):
            missing.append(name)
    assert "compute_twist" in missing and "compute_shear_energy" not in missing
    with pytest.raises(AttributeError):
        _ = rod.surely_not_a_rod_attribute


def test_simulator_members_exist_or_raise():
    class Ref(
        elastica.BaseSystemCollection,
        elastica.Constraints,
        elastica.Forcing,
        elastica.Damping,
        elastica.CallBacks,
        elastica.Connections,
        elastica.Contact,
    ):
        pass

    class Ours(
        sk.BaseSystemCollection,
        sk.Constraints,
        sk.Forcing,
        sk.Damping,
        sk.CallBacks,
        sk.Connections,
        sk.Contact,
    ):
        pass

    ours = Ours()
    for name in sorted(n for n in dir(Ref()) if not n.startswith("_")):
        assert hasattr(ours, name), name


def _two_sims():
    def build(ea):
        Sim = simulator_class(ea, "Forcing")

        sim = Sim()
        sim.append(small_rod(ea))
        sim.finalize()
        return sim

    return build(elastica), build(sk)


def test_a_pyelastica_stepper_on_a_softkoop_simulator_fails_clearly():
    _, sim = _two_sims()
    with pytest.raises(TypeError, match=r"PyElastica stepper.*softkoop\.elastica"):
        elastica.PositionVerlet().step(sim, np.float64(0.0), np.float64(1e-4))
    with pytest.raises(TypeError, match="ea.PositionVerlet"):
        elastica.integrate(elastica.PositionVerlet(), sim, 1e-3, 10, progress_bar=False)


def test_a_softkoop_stepper_on_a_pyelastica_simulator_fails_clearly():
    ref, _ = _two_sims()
    with pytest.raises(TypeError, match="expected a softkoop.elastica simulator"):
        sk.PositionVerlet().step(ref, np.float64(0.0), np.float64(1e-4))
    with pytest.raises(TypeError, match="expected a softkoop.elastica simulator"):
        sk.integrate(sk.PositionVerlet(), ref, 1e-3, 10, progress_bar=False)


def _docs_sections():
    text = DOCS.read_text()
    supported = text.split("## Supported subset", 1)[1].split("## Not supported", 1)[0]
    unsupported = text.split("## Not supported", 1)[1].split("\n## ", 1)[0]

    def ticked(section):  # `a.b.c` names a, b and c
        return {
            part
            for name in re.findall(r"`([A-Za-z_][A-Za-z0-9_.]*)", section)
            for part in name.split(".")
            if part
        }

    return ticked(supported), ticked(unsupported)


def _pyelastica_modules():
    return sorted(m.name for m in pkgutil.walk_packages(elastica.__path__, "elastica."))


def test_every_pyelastica_module_imports_or_raises():
    """Each module of pyelastica 1.0.0 imports as ``softkoop.<module>`` (and then each of its
    public names exists or raises as above), or the import raises NotImplementedError naming
    it; the docs list each module where it belongs."""
    text = DOCS.read_text()
    unsupported_text = text.split("## Not supported", 1)[1].split("\n## ", 1)[0]
    imported = []
    for name in _pyelastica_modules():
        short = name.removeprefix("elastica.")
        try:
            ours = importlib.import_module(f"softkoop.{name}")
        except NotImplementedError as exc:
            # It names the module, or the missing package it is in (experimental.interaction).
            parts = name.split(".")
            named = [".".join(parts[:i]) for i in range(2, len(parts) + 1)]
            assert any(f"module softkoop.{m} " in str(exc) for m in named), str(exc)
            assert "docs/elastica.md" in str(exc), str(exc)
            assert f"`{short}`" in unsupported_text, f"{short} is not in the not-supported list"
            continue
        imported.append(short)
        for n in _public_names(importlib.import_module(name)):
            _check_name(ours, n, name)
    assert {"rod.cosserat_rod", "timestepper.symplectic_steppers", "restart"} <= set(imported)
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("softkoop.elastica.surely_not_a_pyelastica_module")


def _instances(ea):
    """A rod, a Cylinder, a Sphere and a Plane of ``ea``."""
    z, x = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    return (
        small_rod(ea),
        ea.Cylinder(np.zeros(3), z, x, 0.1, 0.01, 1000.0),
        ea.Sphere(np.zeros(3), 0.01, 1000.0),
        ea.Plane(np.zeros(3), z),
    )


def test_system_instance_members_exist_or_raise():
    """Every public member of a pyelastica rod, rigid body and plane *instance* (arrays and
    methods) exists on softkoop's or raises NotImplementedError naming it."""
    for theirs, ours in zip(_instances(elastica), _instances(sk)):
        for name in sorted(n for n in dir(theirs) if not n.startswith("_")):
            _check_name(ours, name, type(ours).__name__)


def test_docs_list_every_pyelastica_name():
    """Each public PyElastica 1.0.0 top-level name and rod method is classified in the docs:
    names that raise here are in the not-supported list, names in the supported list work."""
    supported, unsupported = _docs_sections()
    rod = small_rod(sk)
    cases = [(sk, n) for n in _public_names(elastica)]
    cases += [(rod, n) for n in dir(elastica.CosseratRod) if not n.startswith("_")]
    for theirs, ours in zip(_instances(elastica), _instances(sk)):  # arrays, methods
        cases += [(ours, n) for n in dir(theirs) if not n.startswith("_")]
    for sub in SUBMODULES:
        ours = importlib.import_module(f"softkoop.elastica.{sub}")
        cases += [(ours, n) for n in _public_names(importlib.import_module(f"elastica.{sub}"))]
    for owner, name in cases:
        assert name in supported | unsupported, f"{name} is in neither list of the docs"
        works = _check_name(owner, name, "docs")
        value = getattr(owner, name) if works else None
        if not works or name in sk._unsupported_names or _construct_raises(value):
            assert name in unsupported, f"{name} raises but is not in the not-supported list"
        if name in supported:
            assert works and not _construct_raises(value), f"{name} is listed but raises"


def _construct_raises(value):
    if not isinstance(value, type):
        return False
    try:
        value()
    except NotImplementedError:
        return True
    except Exception:  # noqa: BLE001 - missing arguments etc.: a working class
        return False
    return False
