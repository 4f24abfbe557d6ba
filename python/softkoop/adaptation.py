"""Online adaptation in the loop: recursive least squares on the controller's own data.

:class:`OnlineAdaptation` wraps a controller with ``control(y_measured, reference)`` and
``set_model(model)`` (:class:`softkoop.offset_free.OffsetFreeMPC`) and an
:class:`softkoop.OnlineEDMD` already fitted on identification data. It records the measured
outputs and the inputs it returns; every ``every`` samples it streams the new snapshot pairs
through the RLS update (exponential forgetting ``OnlineEDMD.forgetting``) and hands the updated
model to the controller, which rebuilds its filter gain, condensed matrices and target
calculator between two samples. Consecutive segments overlap by ``n_delays + 1`` samples so
that every snapshot pair enters the RLS exactly once. ``enabled = False`` switches adaptation
off (the wrapper then only forwards calls).
"""

from __future__ import annotations

import time

import numpy as np

from softkoop._validation import as_array, positive_int

__all__ = ["AdaptingController", "OnlineAdaptation"]


class AdaptingController:
    """Base of the controllers that adapt a wrapped controller's model from its own samples:
    the wrapped controller's checks, its attributes forwarded, and the records of the loop.

    Parameters
    ----------
    controller : object with ``control(y_measured, reference)`` and ``set_model(model)``
    every : int
        Samples between two updates.
    enabled : bool
        False: never update (a switch for comparisons).
    """

    def __init__(self, controller, *, every: int = 25, enabled: bool = True):
        for attr in ("control", "set_model"):
            if not callable(getattr(controller, attr, None)):
                raise TypeError(f"controller: a {type(controller).__name__} has no {attr}() method")
        self.controller = controller
        self.every = positive_int(every, "every")
        self.enabled = bool(enabled)

    def __getattr__(self, name):
        # Anything else (timings, qp_failures, model, ...) is the wrapped controller's.
        if name == "controller":
            raise AttributeError(name)
        return getattr(self.controller, name)

    def _reset_records(self) -> None:
        """Forget the recorded outputs and inputs, the update count and the update times."""
        self._Y: list = []
        self._U: list = []
        self.n_updates = 0
        self.adapt_timings = {"rls": [], "rebuild": []}


class OnlineAdaptation(AdaptingController):
    """Adapt a controller's model online from its own closed-loop data.

    Parameters
    ----------
    controller : object with ``control(y_measured, reference)`` and ``set_model(model)``
    online : OnlineEDMD
        Fitted (its scalers and dictionary define the lifted state the controller uses).
    every : int
        Samples between two updates.
    enabled : bool
        False: never update (a switch for comparisons).

    Attributes
    ----------
    adapt_timings : dict of lists [s] per update: ``rls`` (streaming the new pairs), ``rebuild``
        (the controller's ``set_model``).
    n_updates : int
    """

    def __init__(self, controller, online, *, every: int = 25, enabled: bool = True):
        super().__init__(controller, every=every, enabled=enabled)
        if not hasattr(online, "partial_fit") or not hasattr(online, "model_"):
            raise TypeError(
                f"online: expected a fitted softkoop.OnlineEDMD, got {type(online).__name__}"
            )
        self.online = online
        self.n_delays = int(online.delays)
        self.reset_history()

    def reset_history(self) -> None:
        self._reset_records()
        self._start = 0

    def control(self, y_measured, reference) -> np.ndarray:
        y = as_array(y_measured, "y_measured", ndim=1)
        u = self.controller.control(y, reference)
        self._Y.append(y.copy())
        self._U.append(np.asarray(u, dtype=np.float64).copy())
        n = len(self._Y)
        if self.enabled and n - self._start >= self.every + self.n_delays + 1:
            a, b = self._start, n  # pairs k = a + d .. b − 2 (the last input has no successor yet)
            tic = time.perf_counter()
            self.online.partial_fit(np.array(self._Y[a:b]), np.array(self._U[a:b]))
            t_rls = time.perf_counter() - tic
            self.controller.set_model(self.online.model_)
            self.adapt_timings["rls"].append(t_rls)
            self.adapt_timings["rebuild"].append(time.perf_counter() - tic - t_rls)
            self.n_updates += 1
            self._start = b - 1 - self.n_delays  # the next segment's first pair is k = b − 1
        return u
