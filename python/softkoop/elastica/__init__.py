"""PyElastica 1.0.0 scripts on the softkoop C++ engine: ``import softkoop.elastica as ea``.

The supported subset (see docs/elastica.md): `BaseSystemCollection` with the Constraints,
Forcing, Damping, Connections and CallBacks mixins; `CosseratRod.straight_rod` and
`CosseratRod.ring_rod`; OneEndFixedBC, FixedConstraint, GeneralConstraint, FreeBC,
HelicalBucklingBC; GravityForces, UniformForces, UniformTorques, EndpointForces,
EndpointForcesSinusoidal, MuscleTorques, MuscleTorquesWithVaryingBetaSplines, SlenderBodyTheory;
AnalyticalLinearDamper, LaplaceDissipationFilter; FreeJoint, HingeJoint, FixedJoint,
get_relative_rotation_two_systems; the Contact mixin with Plane, RodPlaneContact,
RodPlaneContactWithAnisotropicFriction, RodRodContact, RodSelfContact, RodCylinderContact and
RodSphereContact with a free or held Cylinder or Sphere, CylinderPlaneContact; the endpoint,
uniform and gravity forcings on a free rigid body; CallBackBaseClass; PositionVerlet, PEFRL;
integrate, extend_stepper_interface; save_state, load_state (rods, planes, rigid bodies); the
rod methods callbacks use (centre of mass, energies); PyElastica's submodule layout
(``softkoop.elastica.external_forces``, ``.boundary_conditions``, ``.joint``, ``.dissipation``,
``.callback_functions``, ``.modules``, ``.contact_forces``, ``.surface``, ``.rigidbody``,
``.restart``, ``.rod``, ``.timestepper``, ``.utils``, ``.typing``).

`finalize()` compiles the description into the engine and the time loop runs in C++;
callbacks are called on their sampling steps only. User `NoForces` subclasses work through a
warned slow path (`SlowPathWarning`). Every other PyElastica name (user rigid bodies, custom
boundary conditions/dampers/joints, PyElastica's internal modules, ...), also when reached
through a rod, a rigid body, the simulator or an import of a PyElastica submodule, raises
NotImplementedError naming it and pointing at docs/elastica.md.
"""

# PyElastica's submodules, so that `ea.typing`, `ea.utils`, ... exist as in PyElastica; they are
# in __all__ because PyElastica's star import (it has no __all__) exports them too.
from . import (
    boundary_conditions,
    callback_functions,
    contact_forces,
    dissipation,
    external_forces,
    joint,
    modules,
    restart,
    rigidbody,
    rod,
    surface,
    timestepper,
    typing,
    utils,
)
from ._callbacks import CallBackBaseClass, MyCallBack
from ._constraints import (
    ConstraintBase,
    FixedConstraint,
    FreeBC,
    GeneralConstraint,
    HelicalBucklingBC,
    OneEndFixedBC,
)
from ._contact import (
    CylinderPlaneContact,
    NoContact,
    RodCylinderContact,
    RodPlaneContact,
    RodPlaneContactWithAnisotropicFriction,
    RodRodContact,
    RodSelfContact,
    RodSphereContact,
)
from ._damping import (
    AnalyticalLinearDamper,
    DamperBase,
    LaplaceDissipationFilter,
    RayleighDissipation,
)
from ._forces import (
    EndpointForces,
    EndpointForcesSinusoidal,
    GravityForces,
    MuscleTorques,
    MuscleTorquesWithVaryingBetaSplines,
    NoForces,
    SlenderBodyTheory,
    SlowPathWarning,
    UniformForces,
    UniformTorques,
)
from ._joints import (
    ConnectionBase,
    FixedJoint,
    FreeJoint,
    HingeJoint,
    get_relative_rotation_two_systems,
)
from ._missing_modules import MISSING_MODULES as _MISSING_MODULES
from ._missing_modules import install as _install_missing_module_finder
from ._restart import load_state, save_state
from ._rigid_bodies import Cylinder, Sphere
from ._rod import CosseratRod
from ._surfaces import Plane
from ._system import (
    BaseSystemCollection,
    CallBacks,
    Connections,
    Constraints,
    Contact,
    Damping,
    Forcing,
)
from ._timestepper import PEFRL, PositionVerlet, extend_stepper_interface, integrate
from ._unsupported import *  # noqa: F401,F403
from ._unsupported import __all__ as _unsupported_names
from ._unsupported import missing_names as _missing_names
from .utils import isqrt

_install_missing_module_finder()

RodBase = CosseratRod
BallJoint = SphericalJoint = FreeJoint  # PyElastica aliases

# PyElastica 1.0.0 top-level names not implemented here (name -> what it is).
__getattr__ = _missing_names(
    "softkoop.elastica",
    {
        "ExportCallBack": "the file-writing callback",
        "MemoryBlockCosseratRod": "PyElastica's memory block (the C++ engine holds the state)",
        "MemoryBlockRigidBody": "rigid bodies",
        "SystemProtocol": "PyElastica's system protocol class",
        "StaticSystemProtocol": "PyElastica's system protocol class",
        "compute_link": "knot theory",
        "compute_twist": "knot theory",
        "compute_writhe": "knot theory",
        "difference_kernel": "PyElastica's numba calculus kernel",
        "difference_kernel_for_block_structure": "PyElastica's numba calculus kernel",
        "position_difference_kernel": "PyElastica's numba calculus kernel",
        "position_average": "PyElastica's numba calculus kernel",
        "quadrature_kernel": "PyElastica's numba calculus kernel",
        "quadrature_kernel_for_block_structure": "PyElastica's numba calculus kernel",
        "inv_skew_symmetrize": "PyElastica's transformation kernel",
        "rotate": "PyElastica's transformation kernel",
        "levi_civita_tensor": "PyElastica's linear-algebra kernel",
        # PyElastica's submodules outside this layout (`ea.transformations`, ...).
        **{n: f"the module elastica.{n}: {w}" for n, w in _MISSING_MODULES.items() if "." not in n},
    },
)

__all__ = [
    "BaseSystemCollection",
    "Constraints",
    "Forcing",
    "Damping",
    "Connections",
    "CallBacks",
    "Contact",
    "CosseratRod",
    "RodBase",
    "ConstraintBase",
    "FreeBC",
    "OneEndFixedBC",
    "FixedConstraint",
    "GeneralConstraint",
    "HelicalBucklingBC",
    "NoForces",
    "GravityForces",
    "UniformForces",
    "UniformTorques",
    "EndpointForces",
    "EndpointForcesSinusoidal",
    "MuscleTorques",
    "MuscleTorquesWithVaryingBetaSplines",
    "SlenderBodyTheory",
    "DamperBase",
    "AnalyticalLinearDamper",
    "LaplaceDissipationFilter",
    "RayleighDissipation",
    "ConnectionBase",
    "FreeJoint",
    "HingeJoint",
    "FixedJoint",
    "BallJoint",
    "SphericalJoint",
    "get_relative_rotation_two_systems",
    "CallBackBaseClass",
    "MyCallBack",
    "NoContact",
    "RodPlaneContact",
    "RodPlaneContactWithAnisotropicFriction",
    "RodRodContact",
    "RodSelfContact",
    "RodCylinderContact",
    "RodSphereContact",
    "CylinderPlaneContact",
    "Plane",
    "Cylinder",
    "Sphere",
    "PositionVerlet",
    "PEFRL",
    "integrate",
    "extend_stepper_interface",
    "SlowPathWarning",
    "isqrt",
    "save_state",
    "load_state",
    "boundary_conditions",
    "callback_functions",
    "contact_forces",
    "dissipation",
    "external_forces",
    "joint",
    "modules",
    "restart",
    "rigidbody",
    "rod",
    "surface",
    "timestepper",
    "typing",
    "utils",
    *_unsupported_names,
]
