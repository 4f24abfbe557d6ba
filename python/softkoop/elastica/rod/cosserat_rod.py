"""``elastica.rod.cosserat_rod`` layout: ``from softkoop.elastica.rod.cosserat_rod import
CosseratRod``."""

from .._rod import CosseratRod
from .._unsupported import missing_names

__all__ = ["CosseratRod"]
__getattr__ = missing_names(
    "softkoop.elastica.rod.cosserat_rod",
    {
        "allocate": "PyElastica's rod allocation (use CosseratRod.straight_rod or ring_rod)",
        "difference_kernel_for_block_structure": "PyElastica's numba calculus kernel",
        "position_average": "PyElastica's numba calculus kernel",
        "position_difference_kernel": "PyElastica's numba calculus kernel",
        "quadrature_kernel_for_block_structure": "PyElastica's numba calculus kernel",
    },
)
