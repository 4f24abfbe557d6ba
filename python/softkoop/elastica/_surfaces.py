"""Static surfaces for contact (PyElastica 1.0.0 ``elastica.surface``)."""

from __future__ import annotations

import numpy as np

from ._errors import UsageValueError
from .utils import Tolerance


class Plane:
    """An infinite static plane (PyElastica ``Plane``); append it to the simulator and use it
    as the second system of ``detect_contact_between(rod, plane)``.

    Parameters
    ----------
    plane_origin : (3,) or (3, 1) array [m]
        A point of the plane.
    plane_normal : (3,) or (3, 1) array
        Unit normal; the side it points to is the side the rod rests on.

    Attributes ``normal`` (3,) and ``origin`` (3, 1) as in PyElastica. The plane never moves.
    """

    REQUISITE_MODULES: list = []

    def __init__(self, plane_origin, plane_normal):
        normal = np.asarray(plane_normal, dtype=np.float64)
        origin = np.asarray(plane_origin, dtype=np.float64)
        if normal.size != 3 or origin.size != 3:
            raise UsageValueError(
                "Plane: plane_origin and plane_normal must each have 3 entries, got "
                f"shapes {origin.shape} and {normal.shape}"
            )
        if not (np.all(np.isfinite(normal)) and np.all(np.isfinite(origin))):
            raise UsageValueError("Plane: plane_origin and plane_normal must be finite")
        if not np.allclose(np.linalg.norm(normal), 1, atol=float(Tolerance.atol())):
            raise UsageValueError(
                f"Plane: plane normal is not a unit vector (norm {np.linalg.norm(normal)}); "
                "pass plane_normal / np.linalg.norm(plane_normal)"
            )
        self.normal = normal.reshape(3)
        self.origin = origin.reshape(3, 1)
