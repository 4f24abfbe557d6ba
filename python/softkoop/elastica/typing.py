"""``elastica.typing`` layout: the type-hint aliases scripts annotate with.

As in PyElastica 1.0.0 the protocol names are forward-reference strings at run time, so an
annotation such as ``system: RodType`` means the same under both imports.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol, TypeAlias

import numpy as np
import numpy.typing as npt

RodBase = "RodBase"
RigidBodyType = "RigidBodyBase"
BaseSystemCollection = "BaseSystemCollection"
SystemCollectionProtocol = "SystemCollectionProtocol"
SystemProtocol = "SystemProtocol"
StaticSystemProtocol = "StaticSystemProtocol"
SymplecticSystemProtocol = "SymplecticSystemProtocol"
StepperProtocol = "StepperProtocol"
BlockSystemProtocol = "BlockSystemProtocol"

StaticSystemType: TypeAlias = "StaticSystemProtocol"
SystemType: TypeAlias = "SystemProtocol"
SystemIdxType: TypeAlias = int
BlockSystemType: TypeAlias = "BlockSystemProtocol"
StepType: TypeAlias = Callable[..., Any]
SteppersOperatorsType: TypeAlias = tuple[tuple[StepType, ...], ...]
RodType: TypeAlias = "RodBase"
SystemCollectionType: TypeAlias = "SystemCollectionProtocol"
ConstrainingIndex: TypeAlias = tuple[int, ...]
ConnectionIndex: TypeAlias = int | np.int32 | list[int] | tuple[int, ...] | npt.NDArray[np.int32]


class OperatorType(Protocol):
    """An operator called with the time (forcings, constraints)."""

    def __call__(self, time: np.float64) -> None: ...


class OperatorCallbackType(Protocol):
    """A callback operator called with the time and the step index."""

    def __call__(self, time: np.float64, current_step: int) -> None: ...


OperatorFinalizeType: TypeAlias = Callable[[], None]
