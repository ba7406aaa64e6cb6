"""The CAN contract between the ECU and the plant: vehicle.dbc, typed codec, E2E, limits.

See docs/can.md for the frame list, the E2E scheme, the receiver checks and the bus load.
"""

# Before any kernel module loads: drop numba cache entries older than their sources.
from dbc import kernel_cache as _kernel_cache

_kernel_cache.refresh_product()

from dbc import limits  # noqa: E402
from dbc.codec import (  # noqa: E402
    COMMAND_FRAME_IDS,
    MAX_COUNTER_DELTA,
    SENSOR_FRAME_IDS,
    STATUS_FRAME_IDS,
    TIMEOUT_CYCLES,
    CommandEncoder,
    CommandReceiver,
    RxResult,
    SensorEncoder,
    SensorReceiver,
    StatusEncoder,
    StatusReceiver,
    command_raw,
    command_signal_names,
    command_unpacker,
    command_values,
    database,
    frame_from_raw,
)
from dbc.types import WHEELS, Commands, EcuMode, EcuStatus, Sensors  # noqa: E402

__all__ = [
    "COMMAND_FRAME_IDS",
    "MAX_COUNTER_DELTA",
    "SENSOR_FRAME_IDS",
    "STATUS_FRAME_IDS",
    "TIMEOUT_CYCLES",
    "WHEELS",
    "CommandEncoder",
    "CommandReceiver",
    "Commands",
    "EcuMode",
    "EcuStatus",
    "RxResult",
    "SensorEncoder",
    "SensorReceiver",
    "Sensors",
    "StatusEncoder",
    "StatusReceiver",
    "command_raw",
    "command_signal_names",
    "command_unpacker",
    "command_values",
    "database",
    "frame_from_raw",
    "limits",
]
