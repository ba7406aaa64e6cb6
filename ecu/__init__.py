"""The ECU: tire-force control allocation for a 4WID-4WIS car (paper section III).

Public API::

    from ecu import Controller, Calibration, Options
    ctl = Controller(Calibration.load("default"), Options())
    out = ctl.step(sensors, reference)   # -> ControllerOutput(commands, diagnostics)

Names are resolved lazily (PEP 562) so that light submodules (ecu.reference,
ecu.calibration, ...) import without pulling in the solver stack.
"""

from __future__ import annotations

# Before any kernel module loads: drop numba cache entries older than their sources.
from dbc import kernel_cache as _kernel_cache

_kernel_cache.refresh_product()

from typing import TYPE_CHECKING, Any  # noqa: E402

if TYPE_CHECKING:
    from ecu.calibration import Calibration
    from ecu.controller import Controller, ControllerOutput, Diagnostics
    from ecu.options import Options

__all__ = ["Calibration", "Controller", "ControllerOutput", "Diagnostics", "Options"]

_WHERE = {
    "Calibration": "ecu.calibration",
    "Controller": "ecu.controller",
    "ControllerOutput": "ecu.controller",
    "Diagnostics": "ecu.controller",
    "Options": "ecu.options",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'ecu' has no attribute {name!r}")
