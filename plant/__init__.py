"""Plant simulator: nonlinear 4WID-4WIS vehicle at the handling limit.

``from plant import VehicleParams, Plant`` -- see docs/plant.md.
"""

# Before any kernel module loads: drop numba cache entries older than their sources.
from dbc import kernel_cache as _kernel_cache

_kernel_cache.refresh_product()

from plant.params import VehicleParams  # noqa: E402
from plant.sim import Plant, PlantState  # noqa: E402

__all__ = ["Plant", "PlantState", "VehicleParams"]
