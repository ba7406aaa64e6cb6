"""Receivers: CAN frames -> the latest valid typed values, with E2E/range/freshness checks.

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
from functools import cached_property
from typing import Any, NamedTuple

import can
import numpy as np

from dbc._codegen import (
    _RAD_PER_DEG,
    _accept_source,
    _builder_source,
    _frame_decoder,
    compile_source,
)
from dbc.burst import FrameBurst
from dbc.e2e import COUNTER_INVALID, COUNTER_MODULO, CRC_STEP, CRC_XOR_OUT
from dbc.spec import MAX_COUNTER_DELTA, FrameSpec, _spec_by_id, _specs
from dbc.types import Commands, EcuMode, EcuStatus, Sensors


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
        # per message index: the receiver's receive entry, its slot, timeout and signal count
        entries = tuple((by_id or {}).get(s.frame_id) for s in specs)
        self.per_kind: tuple = tuple(
            (e, None if e is None else e[1], s.timeout_s, len(s.signals))
            for e, s in zip(entries, specs, strict=True))
        self.n_signals = tuple(len(s.signals) for s in specs)
        self._kernel = K.decode_frames
        self._sig_i = np.array(sig_i, dtype=np.int64).reshape(-1, 6)
        self._sig_f = np.array(sig_f, dtype=np.float64).reshape(-1, 2)
        self._msg = np.array(msg, dtype=np.int64)
        self._crc_step = np.array(CRC_STEP, dtype=np.int64)
        self._width = max(self.n_signals, default=0) or 1
        self._alloc(16)
        # per 11-bit ID: its message index, or not this receiver's (the other direction's
        # IDs apart), for receive_rows
        self._id_kind = np.full(K.MAX_STANDARD_ID + 1, K.ID_UNKNOWN, dtype=np.int64)
        for fid in _spec_by_id():
            if 0 <= fid <= K.MAX_STANDARD_ID:
                self._id_kind[fid] = K.ID_NOT_MINE
        for fid, k in self.index.items():
            if 0 <= fid <= K.MAX_STANDARD_ID:
                self._id_kind[fid] = k
        self._row_meta: dict[tuple, np.ndarray] = {}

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

    def row_meta(self, burst: FrameBurst) -> np.ndarray:
        """The burst's IDs and DLCs as a (2, n) array (kept per layout)."""
        key = (burst.ids, burst.dlcs)
        meta = self._row_meta.get(key)
        if meta is None:
            meta = np.array((burst.ids, burst.dlcs), dtype=np.int64).reshape(2, len(burst.ids))
            if len(self._row_meta) < _ROW_LAYOUTS_MAX:
                self._row_meta[key] = meta
        return meta


_ROW_LAYOUTS_MAX = 64  # distinct (IDs, DLCs) burst layouts whose arrays a decoder keeps
# receive_rows' verdicts of the checks before decoding (dbc._kernels.ROW_*; tested equal)
_ROW_UNKNOWN_ID, _ROW_NOT_MINE, _ROW_LENGTH = 5, 6, 7


_ROW_RESYNC = 8  # receive_rows: the frame only set the counter reference (tested equal)
_ROW_REJECTS = {**_BURST_REJECTS, _ROW_UNKNOWN_ID: "unknown_id", _ROW_LENGTH: "length",
                _ROW_RESYNC: "resync"}


class _RowState:
    """One direction's receive state as arrays (``dbc._kernels.receive_rows``): per
    message its counter reference, times, stale flag and values, with what moves them
    to and from the receivers' slots."""

    def __init__(self, specs: tuple[FrameSpec, ...], dec: _BurstDecoder) -> None:
        from dbc import _kernels as K  # noqa: N812

        n = len(specs)
        self._dec = dec
        self._n_signals = dec.n_signals
        self.st_i = np.zeros((n, 6), dtype=np.int64)
        self.st_f = np.zeros((n, 3), dtype=np.float64)
        self.st_f[:, K.ST_TIMEOUT] = [s.timeout_s for s in specs]
        self.st_v = np.zeros((n, dec._width), dtype=np.float64)
        self._params = np.array((int(CRC_XOR_OUT), COUNTER_INVALID, COUNTER_MODULO,
                                 MAX_COUNTER_DELTA), dtype=np.int64)
        self._out = np.zeros((4, 16), dtype=np.int64)
        self._scratch = np.zeros((16, dec._width), dtype=np.float64)
        self._flags = np.zeros(n, dtype=np.int64)
        self._names = tuple(s.name for s in specs)
        self._kernel = K.receive_rows
        self._stale_kernel = K.stale_rows
        self._all_seen = False

    def from_slots(self, slots: tuple[_Slot, ...]) -> None:
        """Take the slots' state."""
        from dbc import _kernels as K  # noqa: N812

        st_i, st_f, st_v = self.st_i, self.st_f, self.st_v
        for k, slot in enumerate(slots):
            st_i[k, K.ST_HAS_COUNTER] = slot.counter is not None
            st_i[k, K.ST_COUNTER] = slot.counter if slot.counter is not None else 0
            st_i[k, K.ST_HAS_T_REF] = slot.t_ref is not None
            st_f[k, K.ST_T_REF] = slot.t_ref if slot.t_ref is not None else 0.0
            st_i[k, K.ST_HAS_T_LAST] = slot.t_last is not None
            st_f[k, K.ST_T_LAST] = slot.t_last if slot.t_last is not None else 0.0
            st_i[k, K.ST_STALE_COUNTED] = slot.stale_counted
            st_i[k, K.ST_HAS_VALUES] = slot.values is not None
            if slot.values is not None:
                st_v[k, : len(slot.values)] = slot.values
        self._all_seen = bool(st_i[:, K.ST_HAS_VALUES].all())

    def to_slots(self, slots: tuple[_Slot, ...]) -> None:
        """Give the slots this state."""
        from dbc import _kernels as K  # noqa: N812

        st_i, st_f, st_v = self.st_i.tolist(), self.st_f.tolist(), self.st_v.tolist()
        for k, slot in enumerate(slots):
            i, f = st_i[k], st_f[k]
            slot.counter = i[K.ST_COUNTER] if i[K.ST_HAS_COUNTER] else None
            slot.t_ref = f[K.ST_T_REF] if i[K.ST_HAS_T_REF] else None
            slot.t_last = f[K.ST_T_LAST] if i[K.ST_HAS_T_LAST] else None
            slot.stale_counted = bool(i[K.ST_STALE_COUNTED])
            slot.values = (tuple(st_v[k][: self._n_signals[k]]) if i[K.ST_HAS_VALUES]
                           else None)

    def receive(self, burst: FrameBurst, t: float) -> tuple[int, int]:
        """The burst's frames at ``t`` through ``receive_rows``: (events, frames)."""
        dec = self._dec
        n = len(burst.ids)
        if n > self._out.shape[1]:
            self._out = np.zeros((4, 2 * n), dtype=np.int64)
            self._scratch = np.zeros((2 * n, dec._width), dtype=np.float64)
        meta = dec.row_meta(burst)
        rows = burst.data
        if not rows.flags.c_contiguous:
            rows = np.ascontiguousarray(rows)
        events = self._kernel(meta, rows, dec._id_kind, dec._sig_i, dec._sig_f, dec._msg,
                              dec._crc_step, self._params, t, _RAD_PER_DEG, self.st_i,
                              self.st_f, self.st_v, self._out, self._scratch)
        return events, n

    def verdicts(self, n: int) -> tuple[list[int], list[int]]:
        """The last ``receive``'s verdict and stale flag per frame."""
        out = self._out[:, :n].tolist()
        return out[1], out[2]

    def value(self, build: Callable) -> Any:
        """The value ``build`` assembles from every message's values; None until all seen."""
        if not self._all_seen:
            from dbc import _kernels as K  # noqa: N812

            self._all_seen = bool(self.st_i[:, K.ST_HAS_VALUES].all())
            if not self._all_seen:
                return None
        return build(self.st_v.tolist())

    def stale(self, t: float, rx: _Receiver) -> list[str]:
        """``stale`` on this state; counts the silences noticed now in ``rx``."""
        if not self._stale_kernel(self.st_i, self.st_f, float(t), self._flags):
            return []
        out = []
        for name, flag in zip(self._names, self._flags.tolist(), strict=True):
            if flag:
                out.append(name)
                if flag == 2:
                    rx.rejects["stale"] = rx.rejects.get("stale", 0) + 1
        return out


class _Receiver:
    """Checks and keeps the latest valid value of every message of one direction."""

    _kinds: tuple[str, ...] = ()

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._specs = tuple(s for k in self._kinds for s in _specs(k))
        self._by_id = {s.frame_id: (s, _Slot(), _frame_decoder(s.name)) for s in self._specs}
        self._slots = {s.name: self._by_id[s.frame_id][1] for s in self._specs}
        self._slot_tuple = tuple(self._slots[s.name] for s in self._specs)
        # (name, slot, timeout) per message, in DBC order: what stale() walks each cycle
        self._freshness = tuple((s.name, self._slots[s.name], s.timeout_s) for s in self._specs)
        self._known = _spec_by_id()
        self._burst: _BurstDecoder | None = None  # built on the first feed_burst
        self._burst_built = False
        # the receive state as arrays (feed_frames); while ``_rows_live`` they hold it
        # and the slots are behind: every reader of the slots calls ``_sync_slots`` first
        self._rows: _RowState | None = None
        self._rows_live = False
        self.rejects: dict[str, int] = {}
        self.ignored = 0
        self.accepted = 0

    @property
    def _slot_list(self) -> tuple[_Slot, ...]:
        """The receive slots in DBC order (brought up to date)."""
        if self._rows_live:
            self._sync_slots()
        return self._slot_tuple

    def _sync_slots(self) -> None:
        """The array state back into the slots, which hold it again."""
        rows = self._rows
        if self._rows_live and rows is not None:
            rows.to_slots(self._slot_tuple)
        self._rows_live = False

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
        if self._rows_live:
            self._sync_slots()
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
        msg: can.Message | None,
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
        if veto is not None and msg is not None:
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
        if self._rows_live:
            self._sync_slots()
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

    def feed_frames(self, burst: FrameBurst, now: float | None = None) -> None:
        """``feed`` of each frame of ``burst.messages()`` (no veto) from the burst's rows, at
        one clock reading (``now``, None: the clock's, read once: the frames arrive
        together): the checks before decoding (ID, DLC), E2E, decoding and the counter,
        freshness and resync rules of every frame in one compiled call on the receive
        state as arrays, which then hold it (the slots are brought up to date by whatever
        reads them next). The same verdicts, counts (in the same order) and state as frame
        by frame (tested equal). Never raises."""
        if not self._burst_built:
            self._burst = _BurstDecoder.for_specs(self._specs, self._by_id)
            self._burst_built = True
        burst_dec = self._burst
        t = self._clock() if now is None else now
        if burst_dec is None or burst.data.shape[1:] != (8,):
            self.feed_burst(burst.messages(), t)
            return
        rows = self._rows
        if rows is None:
            rows = self._rows = _RowState(self._specs, burst_dec)
        if not self._rows_live:
            rows.from_slots(self._slot_tuple)
            self._rows_live = True
        try:
            events, n = rows.receive(burst, float(t))
        except Exception:  # rows the kernel cannot read: frame by frame finds the reasons
            self.feed_burst(burst.messages(), t)
            return
        if not events:
            self.accepted += n
            return
        status, stale = rows.verdicts(n)
        accepted = 0
        for j, verdict in enumerate(status):
            if stale[j]:
                self._reject("stale")
            if verdict == _DECODED:
                accepted += 1
            elif verdict == _ROW_NOT_MINE:
                self.ignored += 1
            else:
                self._reject(_ROW_REJECTS[verdict])
        self.accepted += accepted

    def stale(self, now: float | None = None) -> list[str]:
        """Names of messages with no valid frame within their timeout (or never)."""
        t = self._clock() if now is None else now
        if self._rows_live and self._rows is not None:
            return self._rows.stale(t, self)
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
        if self._rows_live:
            self._sync_slots()
        return self._slots[name].t_last

    def raw_values(self, name: str) -> tuple[float, ...] | None:
        """Latest valid decoded values of one message, in signal order (SI units)."""
        if self._rows_live:
            self._sync_slots()
        return self._slots[name].values

    def _fields(self) -> dict[str, Any] | None:
        if self._rows_live:
            self._sync_slots()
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
        self._build = compile_source(_builder_source(self._specs, "Sensors"), "build_Sensors")
        self._build_rows = compile_source(_builder_source(self._specs, "Sensors", rows=True),
                                          "build_rows_Sensors")

    def value(self) -> Sensors | None:
        """Sensors from the latest valid frame of every message; None until all seen."""
        if self._rows_live and self._rows is not None:
            return self._rows.value(self._build_rows)
        return self._build(self._slot_list)


class CommandReceiver(_Receiver):
    """Plant side: checks command frames and assembles ``Commands``."""

    _kinds = ("command",)

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(clock)
        self._build = compile_source(_builder_source(self._specs, "Commands"), "build_Commands")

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
        if self._rows_live:
            self._sync_slots()
        entry = self._accepting.get(msg.arbitration_id)
        if entry is None:
            return None
        try:
            return entry[0](self, entry[1], msg, now, prev, t_prev)
        except Exception:
            return None

    @cached_property
    def _accepting(self) -> dict[int, tuple[Callable, _Slot]]:
        return {s.frame_id: (compile_source(_accept_source(s), f"accept_{s.name}"),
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
