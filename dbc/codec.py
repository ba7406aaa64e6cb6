"""Typed codec over vehicle.dbc: encoders with E2E, receivers with E2E/range/freshness checks.

The stable import path of the codec; each part lives in its own module:

- ``dbc.spec``: the DBC database and its messages resolved into ``FrameSpec`` /
  ``SignalSpec`` (kept on disk by ``dbc.spec_cache``), the frame-ID sets;
- ``dbc._codegen``: the generated straight-line encoders, decoders, acceptors and
  builders the per-frame paths run;
- ``dbc.encoders``: typed values -> frames (``SensorEncoder``, ``CommandEncoder``,
  ``StatusEncoder``, ``frame_from_raw``);
- ``dbc.receivers``: frames -> typed values with the receiver rules (``SensorReceiver``,
  ``CommandReceiver``, ``StatusReceiver``, ``RxResult``);
- ``dbc.command_unpack``: raw integers of command frames for the raw-unit limit checks.
"""

from dbc._codegen import (
    MESSAGE_SLOTS_KNOWN,
    _accept_source,
    _builder_source,
    _decoder_source,
    _encoder_source,
    _frame_decoder,
    _frame_encoder,
    _raw_source,
    compile_source,
    frame_lines,
)
from dbc.command_unpack import (
    command_raw,
    command_signal_names,
    command_unpacker,
    command_values,
)
from dbc.e2e import crc8_from_register
from dbc.encoders import (
    CommandEncoder,
    SensorEncoder,
    StatusEncoder,
    _pack,
    _pack_fast,
    _SensorVectorTables,
    _to_raw,
    frame_from_raw,
)
from dbc.receivers import (
    _BURST_REJECTS,
    _DECODED,
    _NOT_DECODED,
    CommandReceiver,
    RxResult,
    SensorReceiver,
    StatusReceiver,
    _BurstDecoder,
    _decode_reference,
    _Receiver,
    _Slot,
)
from dbc.spec import (
    COMMAND_FRAME_IDS,
    CONTROL_PERIOD_MS,
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    DBC_PATH,
    MAX_COUNTER_DELTA,
    SENSOR_FRAME_IDS,
    STATUS_FRAME_IDS,
    TIMEOUT_CYCLES,
    FrameSpec,
    SignalSpec,
    _all_specs,
    _spec_by_id,
    _specs,
    command_specs,
    database,
    resolve_specs,
    sensor_specs,
    spec_by_name,
    status_specs,
)

__all__ = [
    "COMMAND_FRAME_IDS",
    "CONTROL_PERIOD_MS",
    "COUNTER_SIGNAL",
    "CRC_SIGNAL",
    "DBC_PATH",
    "MAX_COUNTER_DELTA",
    "MESSAGE_SLOTS_KNOWN",
    "SENSOR_FRAME_IDS",
    "STATUS_FRAME_IDS",
    "TIMEOUT_CYCLES",
    "_BURST_REJECTS",
    "_DECODED",
    "_NOT_DECODED",
    "CommandEncoder",
    "CommandReceiver",
    "FrameSpec",
    "RxResult",
    "SensorEncoder",
    "SensorReceiver",
    "SignalSpec",
    "StatusEncoder",
    "StatusReceiver",
    "_BurstDecoder",
    "_Receiver",
    "_SensorVectorTables",
    "_Slot",
    "_accept_source",
    "_all_specs",
    "_builder_source",
    "_decode_reference",
    "_decoder_source",
    "_encoder_source",
    "_frame_decoder",
    "_frame_encoder",
    "_pack",
    "_pack_fast",
    "_raw_source",
    "_spec_by_id",
    "_specs",
    "_to_raw",
    "command_raw",
    "command_signal_names",
    "command_specs",
    "command_unpacker",
    "command_values",
    "compile_source",
    "crc8_from_register",
    "database",
    "frame_from_raw",
    "frame_lines",
    "resolve_specs",
    "sensor_specs",
    "spec_by_name",
    "status_specs",
]
