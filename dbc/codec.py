"""Typed codec over vehicle.dbc: encoders with E2E, receivers with E2E/range/freshness checks.

The DBC is loaded once (``database()``). Each message is pre-resolved into a ``FrameSpec``
(raw limits, scaling, Data ID register, which typed field each signal carries; its cantools
message on demand) so the per-frame path does no name lookups. The resolved specs are kept
on disk (``dbc.spec_cache``): a process that finds them there neither imports cantools nor
parses the DBC before its first frame. Values are rounded to raw integers
here with ``round`` (half-even, as cantools does) and handed to cantools unscaled.

Receiver rules (documented in docs/can.md):
- reject reasons: "frame_type" (remote/error frame), "unknown_id" (extended ID or an ID
  not in the DBC), "length", "crc", "counter" (invalid value 15, repeated, or a jump of more
  than MAX_COUNTER_DELTA), "resync" (the frame only set the counter reference, see
  below), "range" (a raw value outside the DBC [min|max]), "stale" (a
  message went silent for longer than its timeout; counted once per silence), "malformed"
  (anything else that made the frame unreadable). A known frame of the other direction is
  ignored, counted in ``ignored``, not in ``rejects``.
- counter: accept a forward step of 1..MAX_COUNTER_DELTA from the reference (the counter
  of the last frame that was accepted or set the reference); a repeat or a jump is
  rejected and leaves the reference (a rejected frame changes no receive state, so a
  spoofer cannot make the real sender's next frame look out of sequence); a real sender
  whose counter jumped is taken up again by the resync below once the reference is
  older than the timeout.
- a caller's own checks (``feed(..., veto=...)``, e.g. the actuator intake's limits)
  run after the E2E checks and before any state moves: a vetoed frame changes nothing.
- resync (AUTOSAR-like, two consecutive frames): at start, and whenever the reference is
  older than the message's timeout (after a silence, or a stuck counter), a frame with a
  valid CRC, range and counter value only sets the reference ("resync" reject); the next
  frame is accepted only with a valid step from it. So a stuck or frozen sender is never
  accepted, and a message is usable one frame after start-up.
- freshness: a message is stale when its last accepted frame is older than
  TIMEOUT_CYCLES x its GenMsgCycleTime.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import can
import numpy as np

from dbc.e2e import (  # COUNTER_INVALID and the CRC table: used by the compiled functions
    COUNTER_INVALID,
    COUNTER_MODULO,
    CRC_STEP,
    CRC_XOR_OUT,
    crc8_from_register,
    data_id_register,
)
from dbc.types import Commands, EcuMode, EcuStatus, Sensors, sensors_from_vector

if TYPE_CHECKING:
    import cantools

DBC_PATH = Path(__file__).with_name("vehicle.dbc")

MAX_COUNTER_DELTA = 2  # accept one lost frame in between; more is a counter fault
TIMEOUT_CYCLES = 3  # a message is stale after 3 of its cycle times without a valid frame
CONTROL_PERIOD_MS = 10

CRC_SIGNAL = "CRC"
COUNTER_SIGNAL = "Counter"


@cache
def database() -> cantools.database.can.Database:
    """The vehicle DBC as a cantools Database, loaded once."""
    import cantools

    db = cantools.database.load_file(str(DBC_PATH))
    if not isinstance(db, cantools.database.can.Database):
        raise TypeError(f"{DBC_PATH} is not a CAN database")
    return db


# --- which typed field each signal carries -------------------------------------------------
# (signal, field, wheel index or None)
_W = ("FL", "FR", "RL", "RR")
_SENSOR_MAP: dict[str, list[tuple[str, str, int | None]]] = {
    "IMU_Accel": [("Ax", "ax_mps2", None), ("Ay", "ay_mps2", None), ("Az", "az_mps2", None)],
    "IMU_Rate": [
        ("YawRate", "yaw_rate_rad_s", None),
        ("RollRate", "roll_rate_rad_s", None),
        ("PitchRate", "pitch_rate_rad_s", None),
    ],
    "INS_Attitude": [
        ("Roll", "roll_rad", None),
        ("Pitch", "pitch_rad", None),
        ("Heading", "heading_rad", None),
    ],
    "INS_Velocity": [("Vx", "vx_mps", None), ("Vy", "vy_mps", None)],
    "INS_Position": [("PosX", "x_m", None), ("PosY", "y_m", None)],
    "WSS_Speeds": [(f"WhlSpd_{w}", "wheel_speed_rad_s", i) for i, w in enumerate(_W)],
    "MCU_F_Status": [("TrqAct_FL", "torque_nm", 0), ("TrqAct_FR", "torque_nm", 1)],
    "MCU_R_Status": [("TrqAct_RL", "torque_nm", 2), ("TrqAct_RR", "torque_nm", 3)],
    "STU_F_Status": [("StrAct_FL", "steer_rad", 0), ("StrAct_FR", "steer_rad", 1)],
    "STU_R_Status": [("StrAct_RL", "steer_rad", 2), ("StrAct_RR", "steer_rad", 3)],
    "SUSP_Travel": [(f"Travel_{w}", "susp_travel_m", i) for i, w in enumerate(_W)],
    "WFT_Loads": [(f"Fz_{w}", "wheel_load_n", i) for i, w in enumerate(_W)],
}
_COMMAND_MAP: dict[str, list[tuple[str, str, int | None]]] = {
    "TorqueCmd_F": [("TrqDem_FL", "torque_nm", 0), ("TrqDem_FR", "torque_nm", 1)],
    "TorqueCmd_R": [("TrqDem_RL", "torque_nm", 2), ("TrqDem_RR", "torque_nm", 3)],
    "SteerCmd_F": [("StrDem_FL", "steer_rad", 0), ("StrDem_FR", "steer_rad", 1)],
    "SteerCmd_R": [("StrDem_RL", "steer_rad", 2), ("StrDem_RR", "steer_rad", 3)],
}
_STATUS_MAP: dict[str, list[tuple[str, str, int | None]]] = {
    "ECU_Status": [
        ("Mode", "mode", None),
        ("SolverStatus", "solver_status", None),
        ("CycleCounter", "cycle_counter", None),
        ("OverrunCount", "overrun_count", None),
        ("SolverIter", "solver_iterations", None),
        ("StepTime", "step_time_us", None),
    ],
}

_SENSOR_ARRAYS = ("wheel_speed_rad_s", "steer_rad", "susp_travel_m", "torque_nm", "wheel_load_n")
_WRAP_FIELDS = {"heading_rad": 2.0 * math.pi, "cycle_counter": 65536}


@dataclass(frozen=True)
class SignalSpec:
    """One data signal: scaling, raw limits, and the typed field it carries."""

    name: str
    field: str
    index: int | None
    scale: float
    offset: float
    raw_min: int
    raw_max: int
    degrees: bool  # DBC carries degrees; typed value is radians
    start: int  # little-endian start bit (cantools layout)
    length: int
    signed: bool


@dataclass(frozen=True)
class FrameSpec:
    """A pre-resolved DBC message with E2E parameters."""

    name: str
    frame_id: int
    length: int
    cycle_time_s: float
    timeout_s: float
    period_ticks: int  # cycle time in control periods
    phase_ticks: int  # GenMsgStartDelayTime in control periods
    data_id: int
    crc_register: int
    signals: tuple[SignalSpec, ...]

    @property
    def message(self) -> Any:
        """The cantools Message (loads the DBC on first use)."""
        return database().get_message_by_name(self.name)


def _raw_limits(sig: Any) -> tuple[int, int]:
    scale = float(sig.scale)
    lo = math.ceil((sig.minimum - sig.offset) / scale - 1e-9)
    hi = math.floor((sig.maximum - sig.offset) / scale + 1e-9)
    return lo, hi


def _build_spec(name: str, mapping: list[tuple[str, str, int | None]]) -> FrameSpec:
    msg = database().get_message_by_name(name)
    if msg.dbc is None or msg.cycle_time is None:
        raise ValueError(f"{name}: the DBC must give its attributes and GenMsgCycleTime")
    attrs = msg.dbc.attributes
    sigs = []
    for sname, field, index in mapping:
        s = msg.get_signal_by_name(sname)
        lo, hi = _raw_limits(s)
        sigs.append(
            SignalSpec(sname, field, index, s.scale, s.offset, lo, hi, s.unit == "deg",
                       s.start, s.length, s.is_signed)
        )
        if s.byte_order != "little_endian":
            raise ValueError(f"{name}.{sname}: the fast packer needs little-endian signals")
    cycle_ms = int(msg.cycle_time)
    delay = attrs.get("GenMsgStartDelayTime")
    delay_ms = int(delay.value) if delay is not None else 0
    data_id = int(attrs["E2EDataID"].value)
    return FrameSpec(
        name=name,
        frame_id=msg.frame_id,
        length=msg.length,
        cycle_time_s=cycle_ms / 1000.0,
        timeout_s=TIMEOUT_CYCLES * cycle_ms / 1000.0,
        period_ticks=max(1, cycle_ms // CONTROL_PERIOD_MS),
        phase_ticks=delay_ms // CONTROL_PERIOD_MS,
        data_id=data_id,
        crc_register=data_id_register(data_id),
        signals=tuple(sigs),
    )


_MAPS = {"sensor": _SENSOR_MAP, "command": _COMMAND_MAP, "status": _STATUS_MAP}


def resolve_specs() -> dict[str, tuple[FrameSpec, ...]]:
    """Every frame spec resolved from the DBC itself (no disk cache)."""
    return {kind: tuple(_build_spec(n, m) for n, m in mapping.items())
            for kind, mapping in _MAPS.items()}


@cache
def _all_specs() -> dict[str, tuple[FrameSpec, ...]]:
    from dbc import spec_cache

    return spec_cache.cached([DBC_PATH, Path(__file__)], resolve_specs)


def _specs(kind: str) -> tuple[FrameSpec, ...]:
    return _all_specs()[kind]


def sensor_specs() -> tuple[FrameSpec, ...]:
    """Frame specs of the sensor messages (plant -> ECU)."""
    return _specs("sensor")


def command_specs() -> tuple[FrameSpec, ...]:
    """Frame specs of the command messages (ECU -> plant)."""
    return _specs("command")


def status_specs() -> tuple[FrameSpec, ...]:
    """Frame specs of the ECU status message."""
    return _specs("status")


@cache
def _spec_by_id() -> dict[int, FrameSpec]:
    return {s.frame_id: s for kind in ("sensor", "command", "status") for s in _specs(kind)}


def spec_by_name(name: str) -> FrameSpec:
    """Frame spec of a message by DBC name."""
    for s in _spec_by_id().values():
        if s.name == name:
            return s
    raise KeyError(name)


SENSOR_FRAME_IDS: frozenset[int] = frozenset(s.frame_id for s in sensor_specs())
COMMAND_FRAME_IDS: frozenset[int] = frozenset(s.frame_id for s in command_specs())
STATUS_FRAME_IDS: frozenset[int] = frozenset(s.frame_id for s in status_specs())


# --- frame building -----------------------------------------------------------------------
def _pack(spec: FrameSpec, raw: dict[str, int], counter: int) -> can.Message:
    raw[CRC_SIGNAL] = 0
    raw[COUNTER_SIGNAL] = counter
    data = bytearray(spec.message.encode(raw, scaling=False, padding=False, strict=False))
    data[0] = crc8_from_register(spec.crc_register, memoryview(data)[1:])
    return can.Message(
        arbitration_id=spec.frame_id, data=data, is_extended_id=False, dlc=spec.length
    )


def _pack_fast(spec: FrameSpec, raw: list[int], counter: int) -> can.Message:
    """Pack raw integers with the cantools-parsed little-endian layout (hot path).

    Equivalent to ``message.encode(..., scaling=False)`` for in-range raw values (tested
    against it); skips cantools' per-call dict handling.
    """
    v = counter << 8
    for sig, r in zip(spec.signals, raw, strict=True):
        v |= (r & ((1 << sig.length) - 1)) << sig.start
    data = bytearray(v.to_bytes(spec.length, "little"))
    data[0] = crc8_from_register(spec.crc_register, memoryview(data)[1:])
    return can.Message(
        arbitration_id=spec.frame_id, data=data, is_extended_id=False, dlc=spec.length
    )


def frame_from_raw(name: str, raw: dict[str, int], counter: int = 0) -> can.Message:
    """Build a frame from raw signal integers with a valid CRC (for tests and tools).

    No range check: this is how a test makes an out-of-range or over-limit frame that is
    otherwise well formed. Raw values must still fit the signal's bit width.
    """
    spec = spec_by_name(name)
    return _pack(spec, dict(raw), counter % COUNTER_MODULO)


def _to_raw(sig: SignalSpec, value: float, saturate: bool) -> int:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{sig.name}: non-finite value {v!r} is never encoded")
    if sig.degrees:
        v = math.degrees(v)
    q = (v - sig.offset) / sig.scale
    if q >= sig.raw_max + 1:
        r = sig.raw_max + 1
    elif q <= sig.raw_min - 1:
        r = sig.raw_min - 1
    else:
        r = round(q)
    if r > sig.raw_max or r < sig.raw_min:
        if not saturate:
            raise ValueError(f"{sig.name}: {value!r} outside the DBC range")
        r = sig.raw_max if r > sig.raw_max else sig.raw_min
    return r


_DEG_PER_RAD = 180.0 / math.pi  # what math.degrees multiplies by
_RAD_PER_DEG = math.pi / 180.0  # what math.radians multiplies by


def _encoder_source(spec: FrameSpec, saturate: bool) -> str:
    """Python source of one message's frame builder: ``_to_raw`` per signal and
    ``_pack_fast`` unrolled into straight-line code with the message's constants in it
    (no plan tuples, loops or attribute look-ups per signal; tested equal to
    ``_Encoder._frame_reference``)."""
    lines = [f"def encode_{spec.name}(value, counter):", "    word = counter << 8"]
    for i, sig in enumerate(spec.signals):
        x, v = f"x{i}", f"v{i}"
        item = f"[{sig.index}]" if sig.index is not None else ""
        lines.append(f"    {x} = value.{sig.field}{item}")
        wrap = _WRAP_FIELDS.get(sig.field)
        if isinstance(wrap, float):
            lines.append(f"    {x} = _remainder({x}, {wrap!r})")
        elif wrap is not None:
            lines.append(f"    {x} = int({x}) % {wrap!r}")
        lines += [f"    {v} = float({x})",
                  f"    if not _isfinite({v}):",
                  f"        raise ValueError(f'{sig.name}: non-finite value {{{v}!r}} is never "
                  "encoded')"]
        if sig.degrees:
            lines.append(f"    {v} = {v} * {_DEG_PER_RAD!r}")
        q = f"{v} / {sig.scale!r}" if sig.offset == 0 else \
            f"({v} - {sig.offset!r}) / {sig.scale!r}"
        lines.append(f"    q = {q}")
        lo, hi = sig.raw_min, sig.raw_max
        if saturate:  # q >= hi rounds to hi or beyond, saturated to hi (and alike at lo)
            lines += [f"    if q >= {hi}:", f"        r = {hi}", f"    elif q <= {lo}:",
                      f"        r = {lo}", "    else:", "        r = round(q)"]
        else:
            lines += [f"    if q >= {hi + 1} or q <= {lo - 1}:",
                      f"        raise ValueError(f'{sig.name}: {{{x}!r}} outside the DBC "
                      "range')",
                      "    r = round(q)",
                      f"    if r > {hi} or r < {lo}:",
                      f"        raise ValueError(f'{sig.name}: {{{x}!r}} outside the DBC "
                      "range')"]
        lines.append(f"    word |= (r & {(1 << sig.length) - 1}) << {sig.start}")
    lines.append(f"    data = bytearray(word.to_bytes({spec.length}, 'little'))")
    crc = str(spec.crc_register)
    for b in range(1, spec.length):
        lines.append(f"    c = CRC_STEP[{crc} ^ data[{b}]]")
        crc = "c"
    lines.append(f"    data[0] = {crc} ^ CRC_XOR_OUT")
    if MESSAGE_SLOTS_KNOWN:
        # can.Message(arbitration_id=..., data=data, is_extended_id=False, dlc=...) with
        # its slots stored directly (tested equal to the constructor's message)
        lines.append("    m = _new_object(_Message)")
        lines += [f"    m.{k} = {v}" for k, v in _message_fields(
            spec.frame_id, "data", spec.length, is_rx=True).items()]
        lines.append("    return m")
    else:
        lines.append(f"    return _Message(arbitration_id={spec.frame_id}, data=data, "
                     f"is_extended_id=False, dlc={spec.length})")
    return "\n".join(lines) + "\n"


# can.Message's slots (python-can 4.x). When they are these, a compiled encoder stores
# them directly instead of calling the constructor (half the cost of a frame's object).
_MESSAGE_SLOTS = frozenset((
    "__weakref__", "arbitration_id", "bitrate_switch", "channel", "data", "dlc",
    "error_state_indicator", "is_error_frame", "is_extended_id", "is_fd", "is_remote_frame",
    "is_rx", "timestamp"))
MESSAGE_SLOTS_KNOWN = frozenset(getattr(can.Message, "__slots__", ())) == _MESSAGE_SLOTS
_new_object = object.__new__


def _message_fields(frame_id: int, data: str, dlc: int, is_rx: bool) -> dict[str, str]:
    """Source of each slot of a standard-ID data frame, as ``can.Message``'s constructor
    sets them from ``arbitration_id``, ``data`` (a bytearray), ``dlc`` and ``is_rx``."""
    return {"timestamp": "0.0", "arbitration_id": str(frame_id), "is_extended_id": "False",
            "is_remote_frame": "False", "is_error_frame": "False", "channel": "None",
            "is_fd": "False", "is_rx": str(is_rx), "bitrate_switch": "False",
            "error_state_indicator": "False", "data": data, "dlc": str(dlc)}


# Names the compiled functions use, looked up in this module at call time (so a test
# that patches e.g. COUNTER_INVALID patches the compiled receivers too).
_isfinite = math.isfinite
_remainder = math.remainder
_Message = can.Message


def _compile(source: str, name: str) -> Callable[..., Any]:
    """Compile generated source; its functions' globals are this module's."""
    namespace: dict[str, Any] = {}
    exec(compile(source, f"<dbc.codec {name}>", "exec"), globals(), namespace)
    return namespace[name]


@cache
def _frame_encoder(name: str, saturate: bool) -> Callable[[Any, int], can.Message]:
    """The compiled frame builder of message ``name``: ``(value, counter) -> frame``."""
    return _compile(_encoder_source(spec_by_name(name), saturate), f"encode_{name}")


class _Encoder:
    """Shared encoder: alive counter per message, raw rounding, E2E."""

    _kind = ""
    _saturate = True

    def __init__(self) -> None:
        self._specs = _specs(self._kind)
        self._counters = [0] * len(self._specs)
        self._encoders = tuple(_frame_encoder(s.name, self._saturate) for s in self._specs)

    def _frame(self, k: int, spec: FrameSpec, value: Any) -> can.Message:
        """One frame of message ``k`` by its compiled builder (advances its counter)."""
        c = self._counters[k]
        self._counters[k] = (c + 1) % COUNTER_MODULO
        return self._encoders[k](value, c)

    def _frame_reference(self, k: int, spec: FrameSpec, value: Any) -> can.Message:
        """The same frame by ``_to_raw`` and ``_pack_fast`` (readable; the oracle of
        ``_frame``). Advances the message's alive counter as ``_frame`` does."""
        raw: list[int] = []
        for sig in spec.signals:
            x = getattr(value, sig.field)
            if sig.index is not None:
                x = x[sig.index]
            wrap = _WRAP_FIELDS.get(sig.field)
            if wrap is not None:
                x = math.remainder(x, wrap) if isinstance(wrap, float) else int(x) % wrap
            raw.append(_to_raw(sig, x, self._saturate))
        c = self._counters[k]
        self._counters[k] = (c + 1) % COUNTER_MODULO
        return _pack_fast(spec, raw, c)

    def encode(self, value: Any) -> list[can.Message]:
        """Encode ``value`` into one frame per message (raises ValueError on non-finite)."""
        counters = self._counters
        out = []
        for k, enc in enumerate(self._encoders):
            c = counters[k]
            counters[k] = (c + 1) % COUNTER_MODULO
            out.append(enc(value, c))
        return out


class SensorEncoder(_Encoder):
    """Plant side: ``Sensors`` -> sensor frames, honouring each message's cycle time.

    One ``encode`` call is one 10 ms control period. A message with a 20 ms cycle is sent
    on every second call, offset by its GenMsgStartDelayTime; the first call sends every
    message (start-up). ``force_all=True`` sends every message. Values outside a signal's
    DBC range saturate at the range (a sensor's measuring range); non-finite values raise
    ValueError. Heading is wrapped to [-pi, pi].
    """

    _kind = "sensor"
    _saturate = True

    def __init__(self) -> None:
        super().__init__()
        self._tick = 0
        self._schedule = tuple((k, s.period_ticks, s.phase_ticks, self._encoders[k])
                               for k, s in enumerate(self._specs))
        self._vector_tables: _SensorVectorTables | None = None

    def encode(self, value: Sensors, force_all: bool = False) -> list[can.Message]:
        """Frames due this period, in DBC order."""
        t = self._tick
        self._tick += 1
        if force_all or t == 0:
            return super().encode(value)
        counters = self._counters
        out = []
        for k, period, phase, enc in self._schedule:
            if t % period == phase:
                c = counters[k]
                counters[k] = (c + 1) % COUNTER_MODULO
                out.append(enc(value, c))
        return out

    def encode_vector(self, values: np.ndarray, force_all: bool = False) -> list[can.Message]:
        """``encode`` of the ``Sensors`` whose flat vector (``dbc.types``) is ``values``:
        the same frames, counters and errors, built by one compiled call for the whole
        period (tested equal)."""
        tables = self._vector_tables
        if tables is None:
            tables = self._vector_tables = _SensorVectorTables(self._specs)
        t = self._tick
        due, due_idx = tables.all if force_all or t == 0 else tables.due_at(t)
        counters = self._counters
        ctr = tables.counters[: len(due)]
        for j, k in enumerate(due):
            ctr[j] = counters[k]
        out = tables.out
        bad = tables.encode(values, due_idx, ctr, out)
        if bad >= 0:  # a non-finite value: the generated builders raise as encode does
            self.encode(sensors_from_vector(values), force_all)
            raise AssertionError("encode accepted values encode_vector refused")
        self._tick = t + 1
        buf = out.tobytes()
        lengths = tables.lengths
        frames = []
        for j, k in enumerate(due):
            c = counters[k]
            counters[k] = (c + 1) % COUNTER_MODULO
            n = lengths[k]
            frames.append(_data_frame(tables.frame_ids[k], bytearray(buf[8 * j : 8 * j + n]), n))
        return frames


def _data_frame_reference(frame_id: int, data: bytearray, dlc: int) -> can.Message:
    return can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, dlc=dlc)


def _data_frame_slots(frame_id: int, data: bytearray, dlc: int) -> can.Message:
    """``_data_frame_reference`` with the message's slots stored directly (tested equal)."""
    m = _new_object(_Message)
    m.timestamp = 0.0
    m.arbitration_id = frame_id
    m.is_extended_id = False
    m.is_remote_frame = False
    m.is_error_frame = False
    m.channel = None
    m.is_fd = False
    m.is_rx = True
    m.bitrate_switch = False
    m.error_state_indicator = False
    m.data = data
    m.dlc = dlc
    return m


_data_frame = _data_frame_slots if MESSAGE_SLOTS_KNOWN else _data_frame_reference


class _SensorVectorTables:
    """The sensor messages as the compiled vector encoder's tables, and its schedule:
    which messages are due at each tick of the encoder's cycle."""

    def __init__(self, specs: tuple[FrameSpec, ...], by_id: dict | None = None) -> None:
        from dbc import _kernels as K  # noqa: N812
        from dbc.types import sensor_channel

        sig_i: list[list[int]] = []
        sig_f: list[list[float]] = []
        msg: list[list[int]] = []
        for spec in specs:
            begin = len(sig_i)
            for sig in spec.signals:
                wrap = _WRAP_FIELDS.get(sig.field)
                if wrap is not None and not isinstance(wrap, float):
                    raise ValueError(f"{sig.name}: an integer wrap has no vector form")
                row = [0] * 7
                row[K.SIG_CHANNEL] = sensor_channel(sig.field, sig.index)
                row[K.SIG_RAW_MIN], row[K.SIG_RAW_MAX] = sig.raw_min, sig.raw_max
                row[K.SIG_DEGREES] = int(sig.degrees)
                row[K.SIG_START], row[K.SIG_LENGTH] = sig.start, sig.length
                row[K.SIG_WRAP] = int(wrap is not None)
                sig_i.append(row)
                sig_f.append([float(sig.scale), float(sig.offset)])
            msg.append([begin, len(sig_i), spec.length, spec.crc_register])
            if spec.length > K.FRAME_BYTES or any(s.start + s.length > 64 for s in spec.signals):
                raise ValueError(f"{spec.name}: not a classic 8-byte frame")
        wraps = {w for w in _WRAP_FIELDS.values() if isinstance(w, float)}
        self._wrap = wraps.pop() if wraps else 1.0
        self._sig_i = np.array(sig_i, dtype=np.int64)
        self._sig_f = np.array(sig_f, dtype=np.float64)
        self._msg = np.array(msg, dtype=np.int64)
        self._crc_step = np.array(CRC_STEP, dtype=np.int64)
        self._kernel = K.encode_frames
        self.lengths = tuple(s.length for s in specs)
        self.frame_ids = tuple(s.frame_id for s in specs)
        n = len(specs)
        self.out = np.zeros((n, K.FRAME_BYTES), dtype=np.uint8)
        self.counters = np.zeros(n, dtype=np.int64)
        every = tuple(range(n))
        self.all = (every, np.array(every, dtype=np.int64))
        self._cycle = math.lcm(*(s.period_ticks for s in specs))
        self._due = []
        for t in range(self._cycle):
            ks = tuple(k for k, s in enumerate(specs) if t % s.period_ticks == s.phase_ticks)
            self._due.append((ks, np.array(ks, dtype=np.int64)))
        self._crc_xor_out = int(CRC_XOR_OUT)

    def due_at(self, tick: int) -> tuple[tuple[int, ...], np.ndarray]:
        """Messages due at ``tick`` (after the first), as ``SensorEncoder.encode`` sends them."""
        return self._due[tick % self._cycle]

    def encode(self, values: np.ndarray, due: np.ndarray, counters: np.ndarray,
               out: np.ndarray) -> int:
        return self._kernel(values, due, counters, self._sig_i, self._sig_f, self._msg,
                            self._crc_step, self._crc_xor_out, _DEG_PER_RAD, self._wrap, out)


class CommandEncoder(_Encoder):
    """ECU side: ``Commands`` -> the four command frames every period.

    Non-finite or out-of-DBC-range values raise ValueError (the limiter guarantees
    neither happens); values are rounded half-even to the signal's LSB.
    """

    _kind = "command"
    _saturate = False

    def encode(self, value: Commands) -> list[can.Message]:
        """The four command frames, in DBC order."""
        return super().encode(value)


class StatusEncoder(_Encoder):
    """ECU side: ``EcuStatus`` -> the status frame.

    The cycle counter wraps at 65536; counts and the step time saturate at their range.
    """

    _kind = "status"
    _saturate = True

    def encode(self, value: EcuStatus) -> list[can.Message]:
        """The status frame (one element)."""
        return super().encode(value)


# --- receivers ----------------------------------------------------------------------------
class RxResult(NamedTuple):
    """Outcome of feeding one frame: accepted, or the reject reason."""

    accepted: bool
    reason: str | None


_OK = RxResult(True, None)


class _Slot:
    """Receive state of one message."""

    __slots__ = ("counter", "stale_counted", "t_last", "t_ref", "values")

    def __init__(self) -> None:
        self.counter: int | None = None  # counter reference
        self.t_ref: float | None = None  # when the reference was set (>= t_last)
        self.t_last: float | None = None  # last accepted frame
        self.values: tuple[float, ...] | None = None
        self.stale_counted = False


def _decode_reference(spec: FrameSpec, word: int) -> tuple[float, ...] | None:
    """SI values of a frame's data signals from its little-endian integer, None when a raw
    value lies outside the DBC [min|max] (readable; the oracle of the compiled decoders)."""
    values = []
    for sig in spec.signals:
        r = (word >> sig.start) & ((1 << sig.length) - 1)
        if sig.signed and r >> (sig.length - 1):
            r -= 1 << sig.length
        if r < sig.raw_min or r > sig.raw_max:
            return None
        v = r * sig.scale + sig.offset
        values.append(math.radians(v) if sig.degrees else v)
    return tuple(values)


def _decoder_source(spec: FrameSpec) -> str:
    """Python source of one message's frame check and decoder: E2E CRC over bytes
    1..n-1 (unrolled, the message's Data ID register in it), the alive counter's invalid
    value, then ``_decode_reference`` unrolled. Returns ``(counter, values)``, or the
    reject reason ("crc", "counter", "range"); the caller has checked ID and length."""
    lines = [f"def decode_{spec.name}(data):"]
    crc = str(spec.crc_register)
    for b in range(1, spec.length):
        lines.append(f"    c = CRC_STEP[{crc} ^ data[{b}]]")
        crc = "c"
    lines += [f"    if {crc} ^ CRC_XOR_OUT != data[0]:", "        return 'crc'",
              "    counter = data[1] & 15", "    if counter == COUNTER_INVALID:",
              "        return 'counter'", "    word = int.from_bytes(data, 'little')"]
    names = []
    for i, sig in enumerate(spec.signals):
        r, v = f"r{i}", f"v{i}"
        lines.append(f"    {r} = (word >> {sig.start}) & {(1 << sig.length) - 1}")
        if sig.signed:
            lines += [f"    if {r} >> {sig.length - 1}:", f"        {r} -= {1 << sig.length}"]
        lines += [f"    if {r} < {sig.raw_min} or {r} > {sig.raw_max}:", "        return 'range'"]
        val = f"{r} * {sig.scale!r} + {sig.offset!r}"
        lines.append(f"    {v} = ({val}) * {_RAD_PER_DEG!r}" if sig.degrees else f"    {v} = {val}")
        names.append(v)
    lines.append(f"    return counter, ({', '.join(names)},)")
    return "\n".join(lines) + "\n"


@cache
def _frame_decoder(name: str) -> Callable[[bytes | bytearray], tuple[int, tuple] | str]:
    """The compiled check and decoder of message ``name``: ``data -> (counter, values)``
    or a reject reason."""
    return _compile(_decoder_source(spec_by_name(name)), f"decode_{name}")


def _accept_source(spec: FrameSpec) -> str:
    """Python source of ``CommandReceiver.accept_within_limits`` for one command message:
    the frame checks of ``_frame_entry``, ``_decoder_source``'s E2E and decoding, the
    acceptance rule of ``_take`` and ``dbc.limits.check_command_values`` unrolled with
    the message's constants; returns None at the first rule the frame does not pass."""
    from dbc import limits

    n = spec.length
    lines = [f"def accept_{spec.name}(rx, slot, msg, now, prev, t_prev):",
             "    data = msg.data",
             "    if (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id",
             "            or (type(data) is not bytearray and type(data) is not bytes)",
             f"            or len(data) != {n} or msg.dlc != {n}):",
             "        return None"]
    decoder = _decoder_source(spec).splitlines()[1:-1]  # body without its return
    lines += [ln.replace("return 'crc'", "return None").replace("return 'counter'", "return None")
              .replace("return 'range'", "return None") for ln in decoder]
    timeout = repr(spec.timeout_s)
    lines += ["    t_last = slot.t_last",
              f"    if t_last is not None and now - t_last > {timeout} and not slot.stale_counted:",
              "        return None",
              "    t_ref = slot.t_ref",
              f"    if t_ref is None or now - t_ref > {timeout}:",
              "        return None",
              "    ref = slot.counter",
              "    if ref is None:",
              "        return None",
              f"    delta = (counter - ref) % {COUNTER_MODULO}",
              f"    if delta == 0 or delta > {MAX_COUNTER_DELTA}:",
              "        return None"]
    k = len(spec.signals)
    lims = limits.command_signal_limits([sig.name for sig in spec.signals])
    for i, (max_raw, _) in enumerate(lims):
        lines += [f"    if r{i} > {max_raw} or r{i} < {-max_raw}:", "        return None"]
    lines += ["    if prev is not None:",
              "        dt = now - t_prev",
              f"        periods = max(1, round(dt / {limits.CONTROL_PERIOD_S!r})) "
              "if _isfinite(dt) else 1"]
    for i, (_, rate_raw) in enumerate(lims):
        lines += [f"        rate = {rate_raw} * periods",
                  f"        p = prev[{i}]",
                  f"        if r{i} - p > rate or p - r{i} > rate:",
                  "            return None"]
    values = ", ".join(f"v{i}" for i in range(k))
    lines += ["    slot.counter = counter", "    slot.t_ref = now", "    slot.t_last = now",
              f"    slot.values = ({values},)", "    slot.stale_counted = False",
              "    rx.accepted += 1",
              f"    return ({', '.join(f'r{i}' for i in range(k))},)"]
    return "\n".join(lines) + "\n"


def _builder_source(specs: tuple[FrameSpec, ...], cls: str) -> str:
    """Python source of a function that assembles ``cls`` from the receive slots of
    ``specs`` (in order), None while any message has no valid frame yet: ``_fields``
    unrolled (per-wheel fields as float64 arrays, 0.0 where no message carries a wheel)."""
    lines = [f"def build_{cls}(slots):"]
    scalars: dict[str, str] = {}
    arrays: dict[str, list[str]] = {}
    for k, spec in enumerate(specs):
        lines.append(f"    m{k} = slots[{k}].values")
        for i, sig in enumerate(spec.signals):
            if sig.index is None:
                scalars[sig.field] = f"m{k}[{i}]"
            else:
                arrays.setdefault(sig.field, ["0.0"] * 4)[sig.index] = f"m{k}[{i}]"
    missing = " or ".join(f"m{k} is None" for k in range(len(specs)))
    lines += [f"    if {missing}:", "        return None"]
    args = [f"{f}={v}" for f, v in scalars.items()]
    args += [f"{f}=np.array(({', '.join(v)}), dtype=np.float64)" for f, v in arrays.items()]
    lines.append(f"    return {cls}({', '.join(args)})")
    return "\n".join(lines) + "\n"


_DECODED, _NOT_DECODED = 0, 4  # dbc._kernels.DECODED, NOT_DECODED (tested equal)
_BURST_REJECTS = {1: "crc", 2: "counter", 3: "range"}  # the kernel's other verdicts


class _BurstDecoder:
    """One direction's messages as the tables of the compiled burst decoder
    (``dbc._kernels.decode_frames``), and its output arrays."""

    def __init__(self, specs: tuple[FrameSpec, ...], by_id: dict | None = None) -> None:
        from dbc import _kernels as K  # noqa: N812

        sig_i: list[list[int]] = []
        sig_f: list[list[float]] = []
        msg: list[list[int]] = []
        for spec in specs:
            begin = len(sig_i)
            for sig in spec.signals:
                row = [0] * 6
                row[K.DEC_RAW_MIN], row[K.DEC_RAW_MAX] = sig.raw_min, sig.raw_max
                row[K.DEC_DEGREES] = int(sig.degrees)
                row[K.DEC_START], row[K.DEC_LENGTH] = sig.start, sig.length
                row[K.DEC_SIGNED] = int(sig.signed)
                sig_i.append(row)
                sig_f.append([float(sig.scale), float(sig.offset)])
            msg.append([begin, len(sig_i), spec.length, spec.crc_register])
        self.index = {s.frame_id: k for k, s in enumerate(specs)}
        # per ID the receiver's (receive entry, message index, length)
        self.table: dict[int, tuple] = {fid: (e, self.index[fid], e[0].length)
                                        for fid, e in (by_id or {}).items()}
        self.n_signals = tuple(len(s.signals) for s in specs)
        self._kernel = K.decode_frames
        self._sig_i = np.array(sig_i, dtype=np.int64).reshape(-1, 6)
        self._sig_f = np.array(sig_f, dtype=np.float64).reshape(-1, 2)
        self._msg = np.array(msg, dtype=np.int64)
        self._crc_step = np.array(CRC_STEP, dtype=np.int64)
        self._width = max(self.n_signals, default=0) or 1
        self._alloc(16)

    @classmethod
    def for_specs(cls, specs: tuple[FrameSpec, ...], by_id: dict) -> _BurstDecoder | None:
        """The decoder, or None when a message is not a classic frame of 64-bit signals
        (those are decoded frame by frame)."""
        if not specs or any(s.length > 8 or any(g.start + g.length > 64 or g.length > 62
                                                for g in s.signals) for s in specs):
            return None
        return cls(specs, by_id)

    def _alloc(self, n: int) -> None:
        self._status = np.zeros(n, dtype=np.int64)
        self._counters = np.zeros(n, dtype=np.int64)
        self._values = np.zeros((n, self._width), dtype=np.float64)
        self._kinds = np.zeros(n, dtype=np.int64)

    def decode(self, datas: list, kinds: list[int]) -> tuple[list, list, list]:
        """Verdicts, counters and value rows of the frames (``kinds[j]`` < 0: not decoded;
        ``datas`` the bytes of the others, in order), as Python lists."""
        n = len(kinds)
        if not datas:
            return [_NOT_DECODED] * n, [0] * n, [()] * n
        if n > self._kinds.size:
            self._alloc(2 * n)
        k = self._kinds[:n]
        k[:] = kinds
        status, counters, values = self._status[:n], self._counters[:n], self._values[:n]
        data = np.frombuffer(b"".join(datas), dtype=np.uint8)
        self._kernel(data, k, self._sig_i, self._sig_f, self._msg, self._crc_step,
                     int(CRC_XOR_OUT), COUNTER_INVALID, _RAD_PER_DEG, status, counters, values)
        return status.tolist(), counters.tolist(), values.tolist()


class _Receiver:
    """Checks and keeps the latest valid value of every message of one direction."""

    _kinds: tuple[str, ...] = ()

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._specs = tuple(s for k in self._kinds for s in _specs(k))
        self._by_id = {s.frame_id: (s, _Slot(), _frame_decoder(s.name)) for s in self._specs}
        self._slots = {s.name: self._by_id[s.frame_id][1] for s in self._specs}
        self._slot_list = tuple(self._slots[s.name] for s in self._specs)
        # (name, slot, timeout) per message, in DBC order: what stale() walks each cycle
        self._freshness = tuple((s.name, self._slots[s.name], s.timeout_s) for s in self._specs)
        self._known = _spec_by_id()
        self._burst: _BurstDecoder | None = None  # built on the first feed_burst
        self._burst_built = False
        self.rejects: dict[str, int] = {}
        self.ignored = 0
        self.accepted = 0

    def _reject(self, reason: str) -> RxResult:
        self.rejects[reason] = self.rejects.get(reason, 0) + 1
        return RxResult(False, reason)

    def feed(
        self,
        msg: can.Message,
        now: float | None = None,
        veto: Callable[[can.Message], str | None] | None = None,
    ) -> RxResult:
        """Check one frame; keep its values if valid. Never raises.

        ``veto`` is called on a frame that passed every E2E and range check (including a
        frame that would only set the counter reference), before any state moves; a
        reason it returns rejects the frame with that reason and leaves the receiver as
        it was (not counted in ``rejects``: the caller counts its own reasons).
        """
        try:
            return self._feed(msg, now, veto)
        except Exception:  # hostile input must never escape as an exception
            return self._reject("malformed")

    def _feed(
        self,
        msg: can.Message,
        now: float | None,
        veto: Callable[[can.Message], str | None] | None = None,
    ) -> RxResult:
        entry = self._frame_entry(msg)
        if isinstance(entry, str):
            return self._not_taken(entry)
        decoded = entry[2](msg.data)
        if isinstance(decoded, str):
            return self._reject(decoded)
        counter, values = decoded
        return self._take(msg, entry, counter, values, now, veto)

    def _frame_entry(self, msg: can.Message) -> tuple[FrameSpec, _Slot, Callable] | str:
        """The checks before decoding (frame type, ID, length): the message's receive
        entry, or the reason the frame is not decoded (nothing counted yet)."""
        if msg.is_error_frame or msg.is_remote_frame:
            return "frame_type"
        fid = msg.arbitration_id
        if msg.is_extended_id:
            return "unknown_id"
        entry = self._by_id.get(fid)
        if entry is None:
            return "not_mine" if fid in self._known else "unknown_id"
        length = entry[0].length
        if len(msg.data) != length or msg.dlc != length:
            return "length"
        return entry

    def _not_taken(self, reason: str) -> RxResult:
        """Count a frame refused before decoding (a known ID of the other direction is
        ignored, not rejected)."""
        if reason == "not_mine":
            self.ignored += 1
            return RxResult(False, "not_mine")
        return self._reject(reason)

    def _take(
        self,
        msg: can.Message,
        entry: tuple[FrameSpec, _Slot, Callable],
        counter: int,
        values: tuple[float, ...],
        now: float | None,
        veto: Callable[[can.Message], str | None] | None,
    ) -> RxResult:
        """Freshness, alive counter and resync of a frame that passed E2E and range."""
        spec, slot, _ = entry
        t = self._clock() if now is None else now
        timeout_s = spec.timeout_s
        if slot.t_last is not None and t - slot.t_last > timeout_s and not slot.stale_counted:
            # A silence noticed (once per silence, stale() agrees): a fact about time, not
            # about this frame, so it is counted whatever the frame's verdict.
            slot.stale_counted = True
            self._reject("stale")
        resync = slot.t_ref is None or t - slot.t_ref > timeout_s
        if not resync:
            ref = slot.counter if slot.counter is not None else counter
            delta = (counter - ref) % COUNTER_MODULO
            if delta == 0 or delta > MAX_COUNTER_DELTA:
                return self._reject("counter")  # repeat or jump: the reference stays
        if veto is not None:
            reason = veto(msg)
            if reason is not None:
                return RxResult(False, reason)
        if resync:
            slot.counter = counter  # resync: this frame is only the reference
            slot.t_ref = t
            return self._reject("resync")
        slot.counter = counter
        slot.t_ref = t
        slot.t_last = t
        slot.values = values
        slot.stale_counted = False
        self.accepted += 1
        return _OK

    def feed_burst(self, msgs: list[can.Message], now: float | None = None) -> None:
        """``feed`` each frame of ``msgs`` in order (no veto), the E2E checks and decoding
        of the whole burst in one compiled call: the same verdicts, counts (in the same
        order) and state as frame by frame (tested equal). Never raises."""
        if not self._burst_built:
            self._burst = _BurstDecoder.for_specs(self._specs, self._by_id)
            self._burst_built = True
        burst = self._burst
        if burst is None:
            for msg in msgs:
                self.feed(msg, now)
            return
        entries: list = []
        kinds: list[int] = []
        datas: list = []
        table = burst.table
        frame_entry = self._frame_entry
        for msg in msgs:
            # the common frame (a standard data frame of a known ID and its length) by one
            # lookup; every other one through _frame_entry, which finds the reason
            try:
                row = table.get(msg.arbitration_id)
                data = msg.data
                common = not (row is None or msg.is_error_frame or msg.is_remote_frame
                              or msg.is_extended_id or len(data) != row[2] or msg.dlc != row[2])
            except Exception:
                common = False
            entry: Any
            if common and row is not None:
                entry = row[0]
            else:
                try:
                    entry = frame_entry(msg)
                    row = None if isinstance(entry, str) else table[entry[0].frame_id]
                    data = msg.data
                except Exception:
                    entry = "malformed"
                    row = None
            if row is not None and (type(data) is bytearray or type(data) is bytes):
                kinds.append(row[1])
                datas.append(data)
            else:
                kinds.append(-1)
            entries.append(entry)
        status, counters, values = burst.decode(datas, kinds)
        take = self._take
        clock = self._clock
        n_signals = burst.n_signals
        accepted = 0
        for j, msg in enumerate(msgs):
            entry = entries[j]
            try:
                if type(entry) is str:
                    self._not_taken(entry)
                    continue
                verdict = status[j]
                if verdict == _DECODED:
                    counter = counters[j]
                    vals = tuple(values[j][: n_signals[kinds[j]]])
                    t = clock() if now is None else now
                    # the frame _take accepts (no silence to count, no resync, a valid
                    # counter step) taken here; any other through _take
                    slot = entry[1]
                    timeout_s = entry[0].timeout_s
                    t_ref = slot.t_ref
                    t_last = slot.t_last
                    ref = slot.counter
                    if (t_ref is not None and ref is not None and t - t_ref <= timeout_s
                            and (t_last is None or slot.stale_counted
                                 or t - t_last <= timeout_s)
                            and 0 < (counter - ref) % COUNTER_MODULO <= MAX_COUNTER_DELTA):
                        slot.counter = counter
                        slot.t_ref = t
                        slot.t_last = t
                        slot.values = vals
                        slot.stale_counted = False
                        accepted += 1
                    else:
                        take(msg, entry, counter, vals, t, None)
                elif verdict == _NOT_DECODED:
                    decoded = entry[2](msg.data)
                    if isinstance(decoded, str):
                        self._reject(decoded)
                    else:
                        take(msg, entry, decoded[0], decoded[1], now, None)
                else:
                    self._reject(_BURST_REJECTS[verdict])
            except Exception:
                self._reject("malformed")
        self.accepted += accepted

    def stale(self, now: float | None = None) -> list[str]:
        """Names of messages with no valid frame within their timeout (or never)."""
        t = self._clock() if now is None else now
        out = []
        for name, slot, timeout_s in self._freshness:
            t_last = slot.t_last
            if t_last is None or t - t_last > timeout_s:
                out.append(name)
                if t_last is not None and not slot.stale_counted:
                    slot.stale_counted = True
                    self.rejects["stale"] = self.rejects.get("stale", 0) + 1
        return out

    def last_rx_time(self, name: str) -> float | None:
        """Clock time of the last accepted frame of message ``name`` (None if never)."""
        return self._slots[name].t_last

    def raw_values(self, name: str) -> tuple[float, ...] | None:
        """Latest valid decoded values of one message, in signal order (SI units)."""
        return self._slots[name].values

    def _fields(self) -> dict[str, Any] | None:
        out: dict[str, Any] = {}
        for s in self._specs:
            vals = self._slots[s.name].values
            if vals is None:
                return None
            for sig, v in zip(s.signals, vals, strict=True):
                if sig.index is None:
                    out[sig.field] = v
                else:
                    arr = out.get(sig.field)
                    if arr is None:
                        arr = out[sig.field] = np.zeros(4)
                    arr[sig.index] = v
        return out


class SensorReceiver(_Receiver):
    """ECU side: checks sensor frames and assembles ``Sensors``."""

    _kinds = ("sensor",)

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(clock)
        self._build = _compile(_builder_source(self._specs, "Sensors"), "build_Sensors")

    def value(self) -> Sensors | None:
        """Sensors from the latest valid frame of every message; None until all seen."""
        return self._build(self._slot_list)


class CommandReceiver(_Receiver):
    """Plant side: checks command frames and assembles ``Commands``."""

    _kinds = ("command",)

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(clock)
        self._build = _compile(_builder_source(self._specs, "Commands"), "build_Commands")

    def value(self) -> Commands | None:
        """Commands from the latest valid frame of every command message; None until all seen."""
        return self._build(self._slot_list)

    def accept_within_limits(self, msg: can.Message, now: float,
                             prev: tuple[int, ...] | None, t_prev: float) -> tuple[int, ...] | None:
        """``feed(msg, now, veto)`` in one pass for the frame it accepts with the raw-unit
        limits as the veto (``dbc.limits.check_command_values`` against ``prev``, the
        last accepted raw values of that ID, ``periods_between(now - t_prev)`` periods
        ago): its raw integers, the receive state moved as ``feed`` moves it. None for
        every other frame, with nothing changed or counted: the caller then ``feed``s it,
        which finds and counts the reason. A standard data frame (bytes or bytearray) of
        a command ID and its length, E2E and range valid, no silence to count, no resync
        due, a valid counter step, within the limits: the frames ``feed`` accepts."""
        entry = self._accepting.get(msg.arbitration_id)
        if entry is None:
            return None
        try:
            return entry[0](self, entry[1], msg, now, prev, t_prev)
        except Exception:
            return None

    @cached_property
    def _accepting(self) -> dict[int, tuple[Callable, _Slot]]:
        return {s.frame_id: (_compile(_accept_source(s), f"accept_{s.name}"),
                             self._by_id[s.frame_id][1]) for s in self._specs}


class StatusReceiver(_Receiver):
    """Logger side: checks the ECU status frame and decodes ``EcuStatus``."""

    _kinds = ("status",)

    def value(self) -> EcuStatus | None:
        """The latest valid ECU status; None until received."""
        f = self._fields()
        if f is None:
            return None
        return EcuStatus(
            cycle_counter=int(f["cycle_counter"]),
            mode=EcuMode(int(f["mode"])),
            overrun_count=int(f["overrun_count"]),
            solver_status=int(f["solver_status"]),
            solver_iterations=int(f["solver_iterations"]),
            step_time_us=float(f["step_time_us"]),
        )


def _raw_source(spec: FrameSpec) -> str:
    """Python source of a function from a frame's integer to the raw integers of its data
    signals, in DBC order (the receivers' unpacking without scaling or range check)."""
    lines = [f"def raw_{spec.name}(word):"]
    for i, sig in enumerate(spec.signals):
        lines.append(f"    r{i} = (word >> {sig.start}) & {(1 << sig.length) - 1}")
        if sig.signed:
            lines += [f"    if r{i} >> {sig.length - 1}:", f"        r{i} -= {1 << sig.length}"]
    lines.append(f"    return ({', '.join(f'r{i}' for i in range(len(spec.signals)))},)")
    return "\n".join(lines) + "\n"


@cache
def _command_unpackers() -> dict[int, tuple[int, Callable[[int], tuple[int, ...]]]]:
    return {s.frame_id: (s.length, _compile(_raw_source(s), f"raw_{s.name}"))
            for s in command_specs()}


def command_unpacker(frame_id: int) -> Callable[[int], tuple[int, ...]]:
    """The raw unpacking of ``command_values`` for one command ID: the frame's
    little-endian integer -> its data signals' raw integers (KeyError for another ID)."""
    return _command_unpackers()[frame_id][1]


def command_signal_names(frame_id: int) -> tuple[str, ...]:
    """Names of the data signals of a command frame, in the order ``command_values`` gives."""
    return tuple(sig.name for sig in _spec_by_id()[frame_id].signals)


def command_values(msg: can.Message) -> tuple[int, ...] | None:
    """Raw integers of the data signals of a command frame, in DBC order (the order of
    ``command_signal_names``); the hot-path form of ``command_raw`` (tested equal).

    None (never raises) when ``msg`` is not a well-formed command frame: wrong frame type,
    ID or length. The CRC and counter are not checked here (the receiver does).
    """
    try:
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return None
        entry = _command_unpackers().get(msg.arbitration_id)
        if entry is None:
            return None
        data = msg.data
        if len(data) != entry[0]:
            return None
        return entry[1](int.from_bytes(data, "little"))
    except Exception:
        return None


def command_raw(msg: can.Message) -> dict[str, int] | None:
    """Raw integers of every signal of a command frame (for the raw-unit limit checks).

    Returns None (never raises) when ``msg`` is not a well-formed command frame: wrong
    frame type, ID or length. The CRC and counter are not checked here (the receiver does).
    """
    try:
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return None
        if msg.arbitration_id not in COMMAND_FRAME_IDS:
            return None
        spec = _spec_by_id()[msg.arbitration_id]
        data = msg.data
        if len(data) != spec.length:
            return None
        # Same integer unpacking as the receivers (tested equal to cantools' raw decode).
        raw = {"CRC": data[0], "Counter": data[1] & 0x0F}
        word = int.from_bytes(data, "little")
        for sig in spec.signals:
            r = (word >> sig.start) & ((1 << sig.length) - 1)
            if sig.signed and r >> (sig.length - 1):
                r -= 1 << sig.length
            raw[sig.name] = r
        return raw
    except Exception:
        return None
