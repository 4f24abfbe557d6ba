"""The registration mixins of a PyElastica 1.0.0 system collection: ``constrain``,
``add_forcing_to``, ``dampen``, ``connect`` and ``collect_diagnostics`` record what a script asks
for in proxies; `_compile.compile_simulator` reads them at finalize.

They live apart from `BaseSystemCollection` (``_system``) so that a rod factory can name a
mixin it requires (``CosseratRod.ring_rod`` requires `Constraints`) without importing the
collection, which imports the rods.
"""

from __future__ import annotations

import numpy as np

from ._callbacks import CallBackBaseClass
from ._constraints import ConstraintBase
from ._damping import DamperBase
from ._errors import UsageTypeError, UsageValueError
from ._forces import NoForces
from ._joints import ConnectionBase


class _Proxy:
    """What ``constrain(rod)``/``add_forcing_to(rod)``/... return; ``using`` records the class."""

    base: type = object
    feature: str = ""

    def __init__(self, sys_idx):
        self.sys_idx = sys_idx
        self.cls = None
        self.args = ()
        self.kwargs = {}

    def using(self, cls, *args, **kwargs):
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise UsageTypeError(
                f"{cls} is not a valid {self.feature} class; derive it from "
                f"softkoop.elastica.{self.base.__name__}"
            )
        self.cls, self.args, self.kwargs = cls, args, kwargs
        return self

    def require_using(self, what):
        if self.cls is None:
            raise RuntimeError(
                f"No {self.feature} provided for {what}, but one was registered. Did you forget "
                "to call the `using` method?"
            )


class _ConstraintProxy(_Proxy):
    base, feature = ConstraintBase, "boundary condition"

    def using(self, cls, *args, constrained_position_idx=(), constrained_director_idx=(), **kwargs):
        super().using(cls, *args, **kwargs)
        self.constrained_position_idx = (
            tuple(np.atleast_1d(constrained_position_idx).tolist())
            if np.size(constrained_position_idx)
            else ()
        )
        self.constrained_director_idx = (
            tuple(np.atleast_1d(constrained_director_idx).tolist())
            if np.size(constrained_director_idx)
            else ()
        )
        return self


class _ForcingProxy(_Proxy):
    base, feature = NoForces, "forcing"


class _DamperProxy(_Proxy):
    base, feature = DamperBase, "damper"


class _CallbackProxy(_Proxy):
    base, feature = CallBackBaseClass, "callback"


class _ConnectProxy(_Proxy):
    base, feature = ConnectionBase, "connection"

    def __init__(self, first, second, first_idx, second_idx):
        super().__init__((first, second))
        self.first_idx, self.second_idx = first_idx, second_idx


def _check_connect_index(idx, n_elems, which):
    allowed = (int, np.integer, list, tuple, np.ndarray)
    if isinstance(idx, bool) or not isinstance(idx, allowed):
        raise UsageTypeError(
            f"Connection index type is not supported: {type(idx)}; use an int "
            "or a list/tuple/array of ints"
        )
    items = list(np.atleast_1d(idx)) if not isinstance(idx, (int, np.integer)) else [idx]
    for i in items:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise UsageTypeError(f"Connection index of {which} rod is not integer: {i}")
        if not -(n_elems + 1) <= i <= n_elems:
            raise UsageValueError(
                f"Connection index of {which} rod exceeds its dof: {i} not in "
                f"[{-(n_elems + 1)}, {n_elems}]"
            )
    return [int(i) for i in items]


class Constraints:
    """Mixin: ``constrain(rod).using(BC, constrained_position_idx=..., constrained_director_idx=...)``."""

    def constrain(self, system):
        self._check_open("constrain")
        proxy = _ConstraintProxy(self.get_system_index(system))
        self._constraint_list.append(proxy)
        return proxy


class Forcing:
    """Mixin: ``add_forcing_to(rod).using(ForcingClass, ...)``."""

    def add_forcing_to(self, system):
        self._check_open("add_forcing_to")
        proxy = _ForcingProxy(self.get_system_index(system))
        self._synchronize.append(("forcing", proxy))
        return proxy


class Damping:
    """Mixin: ``dampen(rod).using(AnalyticalLinearDamper, ...)``."""

    def dampen(self, system):
        self._check_open("dampen")
        proxy = _DamperProxy(self.get_system_index(system))
        self._damper_list.append(proxy)
        return proxy


class Connections:
    """Mixin: ``connect(rod1, rod2, first_connect_idx, second_connect_idx).using(Joint, ...)``."""

    def connect(self, first_rod, second_rod, first_connect_idx=(), second_connect_idx=()):
        self._check_open("connect")
        i1 = self.get_system_index(first_rod)
        i2 = self.get_system_index(second_rod)
        if type(first_connect_idx) is not type(second_connect_idx):
            raise UsageTypeError(
                f"Type of first_connect_idx: {type(first_connect_idx)} is different than "
                f"second_connect_idx: {type(second_connect_idx)}"
            )
        a = _check_connect_index(first_connect_idx, self[i1].n_elems, "first")
        b = _check_connect_index(second_connect_idx, self[i2].n_elems, "second")
        if len(a) != len(b):
            raise UsageValueError(
                "first_connect_idx and second_connect_idx must have the same "
                f"length, got {len(a)} and {len(b)}"
            )
        if i1 == i2 and any(
            x % (self[i1].n_elems + 1) == y % (self[i1].n_elems + 1) for x, y in zip(a, b)
        ):
            raise UsageValueError("connect: a rod cannot be joined to itself at the same index")
        proxy = _ConnectProxy(i1, i2, a, b)
        self._synchronize.append(("connection", proxy))
        return proxy


class CallBacks:
    """Mixin: ``collect_diagnostics(rod | list | tuple | dict | ...).using(CB, step_skip=..., ...)``."""

    def collect_diagnostics(self, system):
        self._check_open("collect_diagnostics")
        if system is Ellipsis:
            idx = tuple(range(len(self)))
        elif isinstance(system, (list, tuple)):
            idx = type(system)(self.get_system_index(s) for s in system)
        elif isinstance(system, dict):
            idx = {k: self.get_system_index(s) for k, s in system.items()}
        else:
            idx = self.get_system_index(system)
        proxy = _CallbackProxy(idx)
        self._callback_list.append(proxy)
        return proxy
