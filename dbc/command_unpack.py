"""Raw integers of command frames, without E2E checks (for the raw-unit limit checks)."""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache

import can
import numpy as np

from dbc import limits
from dbc._codegen import _raw_source, compile_source
from dbc.spec import COMMAND_FRAME_IDS, _spec_by_id, command_specs


@cache
def _command_unpackers() -> dict[int, tuple[int, Callable[[int], tuple[int, ...]]]]:
    return {s.frame_id: (s.length, compile_source(_raw_source(s), f"raw_{s.name}"))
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


def _applier_source(frame_id: int) -> str:
    """Python source of ``dbc.limits.apply_command_values`` for one command ID: each signal's
    SI value written into its wheel's element, straight-line with the targets in it (the
    same float operations)."""
    lines = [f"def apply_{frame_id:x}(values, torque_nm, steer_rad):"]
    for i, (is_torque, wheel) in enumerate(limits.command_targets(command_signal_names(frame_id))):
        if is_torque:
            lines.append(f"    torque_nm[{wheel}] = values[{i}] * TORQUE_LSB_NM")
        else:
            lines.append(f"    steer_rad[{wheel}] = _radians(values[{i}] * STEER_LSB_DEG)")
    return "\n".join(lines) + "\n"


ValueApplier = Callable[[tuple[int, ...], np.ndarray, np.ndarray], None]


@cache
def command_applier(frame_id: int) -> ValueApplier:
    """``limits.apply_command_values(values, command_targets(names), torque_nm, steer_rad)``
    for command ID ``frame_id``'s raw values (``command_values`` order), compiled (tested
    equal; KeyError for another ID)."""
    if frame_id not in COMMAND_FRAME_IDS:
        raise KeyError(frame_id)
    namespace: dict = {}
    scope = {"TORQUE_LSB_NM": limits.TORQUE_LSB_NM, "STEER_LSB_DEG": limits.STEER_LSB_DEG,
             "_radians": math.radians}
    exec(compile(_applier_source(frame_id), f"<dbc.command_unpack apply_{frame_id:x}>",
                 "exec"), scope, namespace)
    return namespace[f"apply_{frame_id:x}"]
