"""sil"""

# Before any kernel module loads: drop numba cache entries older than their sources.
from dbc import kernel_cache as _kernel_cache

_kernel_cache.refresh_product()
