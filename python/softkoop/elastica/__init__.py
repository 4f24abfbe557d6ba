"""PyElastica 1.0.0 scripts on the softkoop C++ engine: ``import softkoop.elastica as ea``.

The supported subset (see docs/elastica.md): `BaseSystemCollection` with the Constraints,
Forcing, Damping, Connections and CallBacks mixins; `CosseratRod.straight_rod`; OneEndFixedBC,
FixedConstraint, GeneralConstraint, FreeBC; GravityForces, UniformForces, UniformTorques,
EndpointForces, MuscleTorques, MuscleTorquesWithVaryingBetaSplines; AnalyticalLinearDamper;
FreeJoint, HingeJoint, FixedJoint, get_relative_rotation_two_systems; CallBackBaseClass;
PositionVerlet, PEFRL; integrate, extend_stepper_interface.

`finalize()` compiles the description into the engine and the time loop runs in C++;
callbacks are called on their sampling steps only. User `NoForces` subclasses work through a
warned slow path (`SlowPathWarning`). Anything else (contact, ring rods, rigid bodies, custom
boundary conditions/dampers/joints, ...) raises NotImplementedError naming it.
"""
from ._callbacks import CallBackBaseClass, MyCallBack
from ._constraints import (ConstraintBase, FixedConstraint, FreeBC, GeneralConstraint,
                           HelicalBucklingBC, OneEndFixedBC)
from ._damping import (AnalyticalLinearDamper, DamperBase, LaplaceDissipationFilter,
                       RayleighDissipation)
from ._forces import (EndpointForces, EndpointForcesSinusoidal, GravityForces, MuscleTorques,
                      MuscleTorquesWithVaryingBetaSplines, NoForces, SlenderBodyTheory,
                      SlowPathWarning, UniformForces, UniformTorques)
from ._joints import (ConnectionBase, FixedJoint, FreeJoint, HingeJoint,
                      get_relative_rotation_two_systems)
from ._rod import CosseratRod
from ._system import (BaseSystemCollection, CallBacks, Connections, Constraints, Contact,
                      Damping, Forcing)
from ._timestepper import PEFRL, PositionVerlet, extend_stepper_interface, integrate
from ._unsupported import *  # noqa: F401,F403
from ._unsupported import __all__ as _unsupported_names

RodBase = CosseratRod
BallJoint = SphericalJoint = FreeJoint  # PyElastica aliases

__all__ = [
    "BaseSystemCollection", "Constraints", "Forcing", "Damping", "Connections", "CallBacks",
    "Contact", "CosseratRod", "RodBase", "ConstraintBase", "FreeBC", "OneEndFixedBC",
    "FixedConstraint", "GeneralConstraint", "HelicalBucklingBC", "NoForces", "GravityForces",
    "UniformForces", "UniformTorques", "EndpointForces", "EndpointForcesSinusoidal",
    "MuscleTorques", "MuscleTorquesWithVaryingBetaSplines", "SlenderBodyTheory", "DamperBase",
    "AnalyticalLinearDamper", "LaplaceDissipationFilter", "RayleighDissipation",
    "ConnectionBase", "FreeJoint", "HingeJoint", "FixedJoint", "BallJoint", "SphericalJoint",
    "get_relative_rotation_two_systems", "CallBackBaseClass", "MyCallBack", "PositionVerlet",
    "PEFRL", "integrate", "extend_stepper_interface", "SlowPathWarning", *_unsupported_names,
]
