"""The local velocity-form model in the loop: a controller whose model is re-identified where it
is tracked, from its own samples.

:class:`LocalModelAdaptation` wraps a controller with ``control(y_measured, reference)`` and
``set_model(model)`` (:class:`softkoop.kinematic_offset_free.KinematicOffsetFreeMPC`, or
:class:`softkoop.offset_free.OffsetFreeMPC`). It records the outputs of the controller's linear
model (the encoded coordinates q of a kinematic controller, ``last_outputs``; the measured y
otherwise) and the inputs it returns, lifts them with the model's own lift, and every ``every``
samples feeds the window to a :class:`softkoop.local_velocity_model.LocalVelocityModel`. When
that accepts a candidate (it passed the stability guard and the one-step prediction test on
data it had not seen), the controller gets the new model between two samples and rebuilds its
filter gain, condensed MPC and target calculator: the prediction, the disturbance estimate and
the target all use the local model's dynamics. Consecutive windows overlap so that every
velocity pair enters once. It uses nothing but the controller's measurements and its inputs.
"""

from __future__ import annotations

import time

import numpy as np

from softkoop._validation import as_array
from softkoop.adaptation import AdaptingController

__all__ = ["LocalModelAdaptation"]


class LocalModelAdaptation(AdaptingController):
    """Re-identify a controller's model online in velocity form (module docstring).

    Parameters
    ----------
    controller : object with ``control(y_measured, reference)``, ``set_model(model)`` and the
        linear model it runs as ``inner.model`` (kinematic) or ``model``
    local : LocalVelocityModel
        Built on that same linear model (``local.global_model``).
    every : int
        Velocity pairs per window (samples between two updates); at least
        ``local.test_horizon``, so that every window holds a start of the prediction test.
    enabled : bool
        False: never update (a switch for comparisons).
    filter_gain : {"recursion", "dare"}
        How the controller's filter reaches its gain on an accepted model (``set_model``'s
        option): by the Riccati recursion, one covariance step per sample (no DARE on the
        control path), or by a new DARE at once.

    Attributes
    ----------
    adapt_timings : dict of lists [s], per window: ``rls`` (lifting, the guards and the solve),
        ``rebuild`` (the controller's ``set_model``, only for accepted windows). Both are also
        added to the controller's ``timings["total"]`` of the sample they ran in.
    n_updates : int, accepted windows (model changes).
    """

    def __init__(
        self,
        controller,
        local,
        *,
        every: int = 25,
        enabled: bool = True,
        filter_gain: str = "recursion",
    ):
        from softkoop.local_velocity_model import LocalVelocityModel

        super().__init__(controller, every=every, enabled=enabled)
        if not isinstance(local, LocalVelocityModel):
            raise TypeError(
                "local: expected a softkoop.local_velocity_model.LocalVelocityModel, "
                f"got {type(local).__name__}"
            )
        if self.every < local.test_horizon:
            # a window of `every` pairs holds no start of a test that long: nothing would pass
            raise ValueError(
                f"every, test_horizon: a window of every={self.every} velocity pairs cannot "
                f"hold a prediction test of local.test_horizon={local.test_horizon} samples; "
                "raise every or lower test_horizon"
            )
        inner = getattr(controller, "inner", None)
        model = getattr(inner, "model", None) if inner is not None else None
        model = model if model is not None else getattr(controller, "model", None)
        if local.global_model is not model:
            raise ValueError(
                "local: its global model must be the controller's linear model "
                "(build the LocalVelocityModel on controller.inner.model)"
            )
        self.local, self.lin = local, model
        if filter_gain not in ("recursion", "dare"):
            raise ValueError(f"filter_gain: expected 'recursion' or 'dare', got {filter_gain!r}")
        self.filter_gain = filter_gain
        self.reset_history()

    def reset_history(self) -> None:
        self._reset_records()
        self._k0 = self.lin.n_delays + 1  # first velocity pair not yet fed

    def reset(self) -> None:
        """Back to the global model, forget the loop's data and reset the controller."""
        if self.local.model is not self.local.global_model:
            self.controller.set_model(self.local.global_model, filter_gain="dare")
        self.local.reset()
        self.controller.reset()
        self.reset_history()

    def control(self, y_measured, reference) -> np.ndarray:
        y = as_array(y_measured, "y_measured", ndim=1)
        u = self.controller.control(y, reference)
        out = getattr(self.controller, "last_outputs", None)
        self._Y.append(np.array(y if out is None else out, dtype=np.float64))
        self._U.append(np.asarray(u, dtype=np.float64).copy())
        n, k0, d = len(self._Y), self._k0, self.lin.n_delays
        # pair k needs z_{k-1}, z_k, z_{k+1} and u_{k-1}, u_k: available for k <= n - 2
        if self.enabled and n - 1 - k0 >= self.every:
            tic = time.perf_counter()
            a = k0 - 1 - d
            Y, U = np.array(self._Y[a:n]), np.array(self._U[a:n])
            Z = self.lin.lift_trajectory(Y, U)  # z_{k0-1} .. z_{n-1}
            rebuild = []

            def set_model(model):  # the local model commits only once the controller took it
                rebuild.append(self.controller.set_model(model, filter_gain=self.filter_gain))

            changed = self.local.update(Z, self.lin.u_scaler.transform(U[d:]), set_model)
            self.adapt_timings["rls"].append(time.perf_counter() - tic - sum(rebuild))
            if changed:
                self.adapt_timings["rebuild"].extend(rebuild)
                self.n_updates += 1
            self._k0 = n - 1
            # the update runs on the control path: it counts in the controller's time of
            # this sample
            total = getattr(self.controller, "timings", {}).get("total")
            if total:
                total[-1] += time.perf_counter() - tic
        return u
