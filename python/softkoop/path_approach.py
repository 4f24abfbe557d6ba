"""A controller that approaches its reference the way its identification path did.

A local model identified by :func:`softkoop.path_identification.path_identification` was
collected by runs that ramp from rest to a nearby path shape, hold it, and only then move along
the kinematic path to the new one. Near an open-loop unstable shape the controller of that model
works where its data were taken, and an approach straight from rest can leave that region for
good. :class:`PathApproach` therefore replaces the reference it is given by the same schedule,
built from the task's reference (which the controller knows) and the rest shape only:

* ``0 ≤ k < approach_steps``: the reference is ramped from rest (linearly in positions, over
  ``ramp_steps``) to the shape ``via`` (e.g. the last path point the controller held before
  the end, :func:`softkoop.path_identification.kinematic_path_reference`);
* then it moves from ``via`` to the task's reference linearly in the kinematic coordinates q
  over ``ramp_steps`` and stays there.

Without ``via`` it is the plain ramp from rest to the reference. With ``ramp="kinematic"`` the
ramps from rest are linear in q too: a strongly bent shape's midpoint with the rest shape in
positions has shortened segments (no shape of the rod), its midpoint in q is a half bend.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_int

__all__ = ["PathApproach", "RAMPS"]

RAMPS = ("positions", "kinematic")  # how a ramp from rest interpolates (``ramp``)


class PathApproach:
    """Wrap ``controller`` (``control(y, r) -> u``) so that it tracks the path schedule to
    ``reference`` (module docstring) whatever reference it is given.

    Parameters
    ----------
    controller : object with ``control(y_measured, reference)``, ``timings``, ``qp_failures``
        and ``reset()`` (e.g. :class:`~softkoop.kinematic_offset_free.KinematicOffsetFreeMPC`).
    chains : softkoop.kinematics.KinematicChains
    rest, reference : (p,) arrays
        The rest shape and the task's reference [m].
    via : (p,) array, optional
        The shape [m] held before the move to the reference (default none: straight from
        rest).
    approach_steps, ramp_steps : int
        Samples of the hold phase (ramp included) and of each ramp.
    ramp : {"positions", "kinematic"}
        How the ramps from rest interpolate: linearly in positions or in the kinematic
        coordinates q (module docstring).
    """

    def __init__(
        self,
        controller,
        chains,
        rest,
        reference,
        *,
        via=None,
        approach_steps: int = 150,
        ramp_steps: int = 30,
        ramp: str = "positions",
    ):
        if ramp not in RAMPS:
            raise ValueError(f"ramp: expected 'positions' or 'kinematic', got {ramp!r}")
        self.ramp = ramp
        p = int(chains.n_outputs)
        self.controller, self.chains = controller, chains
        self.rest = as_array(rest, "rest", shape=(p,)).copy()
        self.reference = as_array(reference, "reference", shape=(p,)).copy()
        self.via = None if via is None else as_array(via, "via", shape=(p,)).copy()
        self.approach_steps = positive_int(approach_steps, "approach_steps", minimum=0)
        self.ramp_steps = positive_int(ramp_steps, "ramp_steps")
        if self.via is not None and self.approach_steps < self.ramp_steps:
            raise ValueError(
                f"approach_steps: must be >= ramp_steps = {self.ramp_steps} with via set (the "
                f"ramp to via must end before the move to the reference), got {approach_steps}"
            )
        self._q1 = chains.encode(self.reference)
        self._q_rest = chains.encode(self.rest)
        self._q_via = None if self.via is None else chains.encode(self.via)
        self._k = 0

    def reference_at(self, k: int) -> np.ndarray:
        """The scheduled reference (p,) [m] of sample k of a run."""
        first = 0 if self.via is None else self.approach_steps
        if k < first:
            return self._from_rest(min(1.0, (k + 1) / self.ramp_steps), self.via, self._q_via)
        s = min(1.0, (k + 1 - first) / self.ramp_steps)
        if s >= 1.0:
            return self.reference
        if not first:
            return self._from_rest(s, self.reference, self._q1)
        return self.chains.decode(self._q_via + s * (self._q1 - self._q_via))

    def _from_rest(self, s, shape, q_shape):
        if s >= 1.0:
            return shape
        if self.ramp == "positions":
            return self.rest + s * (shape - self.rest)
        return self.chains.decode(self._q_rest + s * (q_shape - self._q_rest))

    def control(self, y_measured, reference=None) -> np.ndarray:
        """Input u_k (m,) from the measured outputs y_k (p,).

        ``reference`` (p,) [m], optional, is the caller's reference schedule: the task's
        reference or a ramp to it from rest (``rest + s (reference − rest)``, 0 ≤ s ≤ 1); the
        path schedule stands in for it. Raises ValueError for any other reference (a
        controller built for a different task)."""
        if reference is not None:
            self._check_reference(reference)
        r = self.reference_at(self._k)
        self._k += 1
        return self.controller.control(y_measured, r)

    def _check_reference(self, reference) -> None:
        r = as_array(reference, "reference", shape=(self.reference.size,))
        d = self.reference - self.rest
        dd = float(d @ d)
        s = float((r - self.rest) @ d) / dd if dd > 0 else 0.0
        off = float(np.abs(r - self.rest - s * d).max())
        tol = 1e-9 * max(1.0, float(np.abs(self.reference).max()))
        if off > tol or not -1e-9 <= s <= 1.0 + 1e-9:
            raise ValueError(
                "reference: this PathApproach was built for another reference (it accepts its "
                f"own reference or a ramp to it from rest; off that ramp by {off:.3g} m at "
                f"s = {s:.3g}); build a PathApproach for the new reference"
            )

    def reset(self) -> None:
        """Restart the schedule and reset the wrapped controller."""
        self._k = 0
        self.controller.reset()

    @property
    def model(self):
        """The wrapped controller's model."""
        return self.controller.model

    @property
    def timings(self) -> dict:
        return self.controller.timings

    @property
    def qp_failures(self) -> int:
        return self.controller.qp_failures

    @property
    def last_target(self):
        return self.controller.last_target
