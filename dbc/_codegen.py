"""Generated Python for the per-frame paths: encoders, decoders, acceptors, builders.

Each function here writes one message's straight-line source (its constants inlined, no
per-signal look-ups) and ``compile_source`` turns it into a function. The readable forms they are
tested equal to live beside their users (``dbc.encoders._to_raw`` / ``_pack_fast``,
``dbc.receivers._decode_reference``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache
from typing import Any

import can
import numpy as np  # noqa: F401  (np.array: used by the compiled builders)

from dbc.e2e import (  # COUNTER_INVALID and the CRC table: used by the compiled functions
    COUNTER_INVALID,  # noqa: F401
    COUNTER_MODULO,
    CRC_STEP,  # noqa: F401
    CRC_XOR_OUT,  # noqa: F401
)
from dbc.spec import _WRAP_FIELDS, MAX_COUNTER_DELTA, FrameSpec, spec_by_name
from dbc.types import Commands, Sensors  # noqa: F401  (built by the compiled builders)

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
    lines += frame_lines(spec)
    lines.append("    return m")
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


def frame_lines(spec: FrameSpec) -> list[str]:
    """Source lines packing the payload ``word`` (counter and signals) into the frame
    ``m`` of ``spec``: the bytes, the E2E CRC over bytes 1.. into byte 0, and the
    ``can.Message`` of a standard-ID data frame (its slots stored directly where they are
    python-can 4.x's, tested equal to the constructor's message)."""
    lines = [f"    data = bytearray(word.to_bytes({spec.length}, 'little'))"]
    crc = str(spec.crc_register)
    for b in range(1, spec.length):
        lines.append(f"    c = CRC_STEP[{crc} ^ data[{b}]]")
        crc = "c"
    lines.append(f"    data[0] = {crc} ^ CRC_XOR_OUT")
    if MESSAGE_SLOTS_KNOWN:
        lines.append("    m = _new_object(_Message)")
        lines += [f"    m.{k} = {v}" for k, v in _message_fields(
            spec.frame_id, "data", spec.length, is_rx=True).items()]
    else:
        lines.append(f"    m = _Message(arbitration_id={spec.frame_id}, data=data, "
                     f"is_extended_id=False, dlc={spec.length})")
    return lines


# Names the compiled functions use, looked up in this module at call time (so a test
# that patches e.g. ``dbc._codegen.COUNTER_INVALID`` patches the compiled receivers too).
_isfinite = math.isfinite
_remainder = math.remainder
_Message = can.Message


def compile_source(source: str, name: str) -> Callable[..., Any]:
    """Compile generated source; its functions' globals are this module's."""
    namespace: dict[str, Any] = {}
    exec(compile(source, f"<dbc._codegen {name}>", "exec"), globals(), namespace)
    return namespace[name]


@cache
def _frame_encoder(name: str, saturate: bool) -> Callable[[Any, int], can.Message]:
    """The compiled frame builder of message ``name``: ``(value, counter) -> frame``."""
    return compile_source(_encoder_source(spec_by_name(name), saturate), f"encode_{name}")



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
    return compile_source(_decoder_source(spec_by_name(name)), f"decode_{name}")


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


def _builder_source(specs: tuple[FrameSpec, ...], cls: str, rows: bool = False) -> str:
    """Python source of a function that assembles ``cls`` from the receive slots of
    ``specs`` (in order), None while any message has no valid frame yet: ``_fields``
    unrolled (per-wheel fields as float64 arrays, 0.0 where no message carries a wheel).

    ``rows``: instead ``build_rows_<cls>(rows)``, the same function from the value rows of
    ``specs`` (row k: message k's values, in signal order), every message seen."""
    name, source = (f"build_rows_{cls}(rows)", "rows[{k}]") if rows else (
        f"build_{cls}(slots)", "slots[{k}].values")
    lines = [f"def {name}:"]
    scalars: dict[str, str] = {}
    arrays: dict[str, list[str]] = {}
    for k, spec in enumerate(specs):
        lines.append(f"    m{k} = {source.format(k=k)}")
        for i, sig in enumerate(spec.signals):
            if sig.index is None:
                scalars[sig.field] = f"m{k}[{i}]"
            else:
                arrays.setdefault(sig.field, ["0.0"] * 4)[sig.index] = f"m{k}[{i}]"
    if not rows:
        missing = " or ".join(f"m{k} is None" for k in range(len(specs)))
        lines += [f"    if {missing}:", "        return None"]
    args = [f"{f}={v}" for f, v in scalars.items()]
    args += [f"{f}=np.array(({', '.join(v)}), dtype=np.float64)" for f, v in arrays.items()]
    lines.append(f"    return {cls}({', '.join(args)})")
    return "\n".join(lines) + "\n"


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
