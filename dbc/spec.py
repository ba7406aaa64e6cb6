"""The CAN contract as data: vehicle.dbc resolved into frame and signal specs.

The DBC is loaded once (``database()``). Each message is pre-resolved into a ``FrameSpec``
(raw limits, scaling, Data ID register, which typed field each signal carries; its cantools
message on demand) so the per-frame path does no name lookups. The resolved specs are kept
on disk (``dbc.spec_cache``): a process that finds them there neither imports cantools nor
parses the DBC before its first frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dbc.e2e import data_id_register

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


def spec_sources() -> list[Path]:
    """The files the resolved specs are made from (the disk cache's key): the DBC, this
    module (the specs' classes and their resolution) and ``dbc.e2e`` (the Data ID register)."""
    from dbc import e2e

    return [DBC_PATH, Path(__file__), Path(e2e.__file__)]


@cache
def _all_specs() -> dict[str, tuple[FrameSpec, ...]]:
    from dbc import spec_cache

    return spec_cache.cached(spec_sources(), resolve_specs)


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
