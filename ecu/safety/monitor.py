"""Safety monitor on the encoded command frames (opendbc style), written apart from the limiter.

Whoever sends the command frames passes them through ``check(msgs, now)`` and sends only
what it returns. Per command frame, on its raw CAN integers (``dbc.command_values``):

1. well formed: a standard data frame with a command ID and the DBC length, else blocked
   ("unknown_id" / "length"); frames of the ECU status ID pass untouched, any other ID is
   blocked as "unknown_id";
2. not twice per period: a second frame of the same ID within one ``check`` call is blocked
   ("duplicate"); with a clock, a frame less than ``min_interval_s`` (half a period by
   default) after the last allowed frame of that ID is blocked ("too_often");
3. a reference exists for each of its actuators, else blocked ("unanchored");
4. magnitude and rate of every actuator signal against the last frame this monitor allowed
   for that actuator (``dbc.limits.check_command_values``, the per-frame form of
   ``check_command_raw``): the limit passes, one LSB more is blocked ("magnitude" / "rate").

Reference reset: a magnitude or rate violation drops the references of the actuators of
that frame; their frames are then blocked ("unanchored") until ``reset(torque_nm,
steer_rad)`` re-anchors on the measured actuator state (the sender's duty after a block,
as opendbc resets its last-command state). Timing blocks (2.) do not touch references.
Initial references (and ``reset()`` without arguments): 0 raw for all eight actuators, the
same as the limiter's, so a fresh limiter and a fresh monitor agree.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import cast

import can
import numpy as np

import dbc
from dbc import limits
from dbc.codec import compile_source, spec_by_name

_TORQUE_SIGNALS = ("TrqDem_FL", "TrqDem_FR", "TrqDem_RL", "TrqDem_RR")
_STEER_SIGNALS = ("StrDem_FL", "StrDem_FR", "StrDem_RL", "StrDem_RR")


def _judge_source(fid: int, names: tuple[str, ...],
                  signal_limits: tuple[tuple[int, int], ...]) -> str:
    """Python source of ``judge_<fid>(values, ref)``: True, with the frame's values taken as
    the references of its actuators, when every signal has a reference and passes its
    magnitude and rate limit (the rules of ``_check_one``, straight-line with the raw
    limits in it; tested equal); else False and ``ref`` untouched."""
    lines = [f"def judge_{fid}(values, ref):",
             f"    {', '.join(f'v{j}' for j in range(len(names)))}, = values"]
    for j, (name, (max_raw, rate_raw)) in enumerate(zip(names, signal_limits, strict=True)):
        lines += [f"    p{j} = ref[{name!r}]",
                  f"    if (p{j} is None or v{j} > {max_raw} or v{j} < {-max_raw}"
                  f" or v{j} - p{j} > {rate_raw} or p{j} - v{j} > {rate_raw}):",
                  "        return False"]
    lines += [f"    ref[{name!r}] = v{j}" for j, name in enumerate(names)]
    lines.append("    return True")
    return "\n".join(lines) + "\n"


class SafetyMonitor:
    """Blocks command frames that break the raw-unit limits; counts blocks by reason."""

    def __init__(
        self,
        period_s: float = limits.CONTROL_PERIOD_S,
        min_interval_s: float | None = None,
    ) -> None:
        self.period_s = period_s
        self.min_interval_s = 0.5 * period_s if min_interval_s is None else min_interval_s
        self._lengths = {
            spec_by_name(n).frame_id: spec_by_name(n).length
            for n in ("TorqueCmd_F", "TorqueCmd_R", "SteerCmd_F", "SteerCmd_R")
        }
        # per command ID: its signals (in dbc.command_values order) and their raw limits
        self._signals = {
            fid: (names := dbc.command_signal_names(fid), limits.command_signal_limits(names))
            for fid in self._lengths
        }
        # per command ID, everything ``_check_one`` needs in one lookup
        self._table = {
            fid: (self._lengths[fid], names, lims, dbc.command_unpacker(fid))
            for fid, (names, lims) in self._signals.items()
        }
        # per command ID, the frame length, unpacking and compiled judgement of ``check``
        self._fast = {
            fid: (length, unpack,
                  compile_source(_judge_source(fid, names, lims), f"judge_{fid}"))
            for fid, (length, names, lims, unpack) in self._table.items()
        }
        self._status_ids = dbc.STATUS_FRAME_IDS
        self._ref: dict[str, int | None] = {}
        self._last_t: dict[int, float] = {}
        self.blocked: dict[str, int] = {}
        self.passed = 0
        # (frame ID, raw signal values) of each command frame the last ``check`` allowed,
        # in order: what was sent, without decoding the frames a second time
        self.allowed_values: list[tuple[int, tuple[int, ...]]] = []
        self.reset()

    def _block(self, reason: str) -> None:
        self.blocked[reason] = self.blocked.get(reason, 0) + 1

    def check(self, msgs: Iterable[can.Message], now: float | None = None) -> list[can.Message]:
        """The frames of ``msgs`` that may be sent, in order; the others are counted.

        A status frame and a command frame that passes every rule are judged and taken
        here in one pass (a command frame by its ID's compiled judgement); every other
        frame through ``_check_one``, which finds and counts its reason (the judgement
        here changes nothing, so the result is ``check_reference``'s: tested equal).
        """
        out: list[can.Message] = []
        seen: set[int] = set()
        allowed = self.allowed_values = []
        fast = self._fast
        status_ids = self._status_ids
        ref = self._ref
        last_t = self._last_t
        min_interval_s = self.min_interval_s
        passed = 0
        for msg in msgs:
            fid = msg.arbitration_id
            entry = fast.get(fid)
            if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
                entry = None
            elif entry is None:
                if fid in status_ids:
                    out.append(msg)
                    passed += 1
                    continue
            else:
                data = msg.data
                if type(data) is bytearray and len(data) == entry[0] and fid not in seen:
                    last = last_t.get(fid) if now is not None else None
                    if last is None or not now - last < min_interval_s:  # type: ignore[operator]
                        values = entry[1](int.from_bytes(data, "little"))
                        if entry[2](values, ref):
                            seen.add(fid)
                            allowed.append((fid, values))
                            if now is not None:
                                last_t[fid] = now
                            out.append(msg)
                            passed += 1
                            continue
            reason = self._check_one(msg, now, seen, allowed)
            if reason is None:
                out.append(msg)
                passed += 1
            else:
                self._block(reason)
        self.passed += passed
        return out

    def check_reference(self, msgs: Iterable[can.Message],
                        now: float | None = None) -> list[can.Message]:
        """``check`` by ``_check_one`` frame by frame (readable; the oracle of ``check``)."""
        out: list[can.Message] = []
        seen: set[int] = set()
        allowed = self.allowed_values = []
        for msg in msgs:
            reason = self._check_one(msg, now, seen, allowed)
            if reason is None:
                out.append(msg)
                self.passed += 1
            else:
                self._block(reason)
        return out

    def _check_one(
        self,
        msg: can.Message,
        now: float | None,
        seen: set[int],
        allowed: list[tuple[int, tuple[int, ...]]],
    ) -> str | None:
        fid = msg.arbitration_id
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return "unknown_id"
        if fid in self._status_ids:
            return None
        entry = self._table.get(fid)
        if entry is None:
            return "unknown_id"
        length, names, signal_limits, unpack = entry
        data = msg.data
        if len(data) != length:
            return "length"
        try:  # the unpacking of dbc.command_values (the frame type, ID and length checked)
            values = unpack(int.from_bytes(data, "little"))
        except Exception:
            return "length"
        if fid in seen:
            return "duplicate"
        if now is not None:
            last = self._last_t.get(fid)
            if last is not None and now - last < self.min_interval_s:
                return "too_often"
        ref = self._ref
        prev_or_none = [ref[n] for n in names]
        if None in prev_or_none:
            return "unanchored"
        prev = cast("list[int]", prev_or_none)
        # magnitude, then rate against the references, signal by signal (the rule of
        # limits.check_command_raw, in the frame's signal order)
        reason = limits.check_command_values(values, prev, signal_limits)
        if reason is not None:
            for n in names:
                ref[n] = None  # drop the references: blocked until reset()
            return reason
        for name, value in zip(names, values, strict=True):
            ref[name] = value
        seen.add(fid)
        allowed.append((fid, values))
        if now is not None:
            self._last_t[fid] = now
        return None

    def reset(
        self,
        torque_nm: Sequence[float] | np.ndarray | None = None,
        steer_rad: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Re-anchor the references on the measured actuator state (None: that axis to 0).

        A non-finite measured element anchors at 0; one beyond the limit at the limit (the
        same rule as the limiter's reset, so both agree after a re-anchor).
        """
        self._set(_TORQUE_SIGNALS, torque_nm, limits.torque_nm_to_raw, limits.TORQUE_MAX_RAW, 1e9)
        self._set(_STEER_SIGNALS, steer_rad, limits.steer_rad_to_raw, limits.STEER_MAX_RAW, 1e3)

    def _set(
        self,
        names: tuple[str, ...],
        values: Sequence[float] | np.ndarray | None,
        to_raw: Callable[[float], int],
        max_raw: int,
        far: float,
    ) -> None:
        if values is None:
            for n in names:
                self._ref[n] = 0
            return
        vals = np.asarray(values, dtype=float).reshape(-1)
        if vals.shape != (4,):
            raise ValueError("need 4 measured values (FL, FR, RL, RR)")
        for n, v in zip(names, vals, strict=True):
            fv = float(v)
            if not math.isfinite(fv):
                self._ref[n] = 0
                continue
            r = to_raw(max(-far, min(far, fv)))
            self._ref[n] = max(-max_raw, min(max_raw, r))

    def references(self) -> dict[str, int | None]:
        """Current raw reference per actuator signal (None: unanchored, frames blocked)."""
        return dict(self._ref)
