"""A burst of classic CAN data frames as arrays: IDs, DLCs and one row of bytes per frame.

The lockstep engine's fast path hands a period's frames between the endpoints in this
form instead of one ``can.Message`` per frame: the sensor encoder writes the bytes into
its preallocated matrix, the ECU's receiver checks and decodes the rows in one compiled
call and the bus log packs them in one call. Every frame of a burst is a standard-ID
(11-bit) data frame of at most 8 bytes, all stamped with the burst's one timestamp;
anything else (remote, error, extended-ID or CAN FD frames) only ever travels as
``can.Message``. ``message(j)`` is frame ``j`` as a receiver gets it off python-can's
virtual wire (``sil.rig.lockstep.received_copy`` of the sender's frame), the form the
frame-by-frame paths take.

A burst's arrays may be its sender's buffers: a burst is valid until the sender's next
one (every receiver in the rig takes what it needs at once).
"""

from __future__ import annotations

from collections.abc import Sequence

import can
import numpy as np

FRAME_BYTES = 8
MAX_STANDARD_ID = 0x7FF


class FrameBurst:
    """``n`` standard-ID data frames: ``ids[j]``, ``dlcs[j]``, bytes ``data[j, :dlcs[j]]``
    (the rest of a row is not part of the frame), all at ``timestamp``."""

    __slots__ = ("data", "dlcs", "ids", "timestamp")

    def __init__(self, ids: Sequence[int], dlcs: Sequence[int], data: np.ndarray,
                 timestamp: float = 0.0) -> None:
        self.ids = tuple(ids)
        self.dlcs = tuple(dlcs)
        self.data = data
        self.timestamp = timestamp

    def __len__(self) -> int:
        return len(self.ids)

    def payload(self, j: int) -> bytes:
        """The data bytes of frame ``j``."""
        return self.data[j, : self.dlcs[j]].tobytes()

    def message(self, j: int) -> can.Message:
        """Frame ``j`` as python-can's virtual bus delivers it to a receiver."""
        return can.Message(
            timestamp=self.timestamp, arbitration_id=self.ids[j], is_extended_id=False,
            is_remote_frame=False, is_error_frame=False, dlc=self.dlcs[j],
            data=bytearray(self.payload(j)), channel=None, is_rx=True,
        )

    def messages(self) -> list[can.Message]:
        """Every frame as ``message`` gives it, in order."""
        return [self.message(j) for j in range(len(self.ids))]

    def select(self, rows: Sequence[int]) -> FrameBurst:
        """The burst of frames ``rows`` (in that order; a copy of their bytes)."""
        index = np.asarray(rows, dtype=np.intp)
        return FrameBurst([self.ids[j] for j in rows], [self.dlcs[j] for j in rows],
                          self.data[index].reshape(-1, FRAME_BYTES), self.timestamp)

    @classmethod
    def from_messages(cls, msgs: Sequence[can.Message], timestamp: float | None = None
                      ) -> FrameBurst:
        """The burst of ``msgs`` (each a standard-ID data frame of at most 8 bytes whose
        DLC is its data's length; ValueError otherwise), stamped ``timestamp`` (None: the
        first frame's, every frame's stamp then must agree)."""
        data = np.zeros((len(msgs), FRAME_BYTES), dtype=np.uint8)
        ids, dlcs = [], []
        for j, m in enumerate(msgs):
            payload = bytes(m.data)
            if (m.is_extended_id or m.is_remote_frame or m.is_error_frame or m.is_fd
                    or not 0 <= m.arbitration_id <= MAX_STANDARD_ID
                    or len(payload) > FRAME_BYTES or m.dlc != len(payload)):
                raise ValueError(f"frame {j} (ID {m.arbitration_id:#x}) is not a classic "
                                 "standard-ID data frame with DLC = its length")
            data[j, : len(payload)] = np.frombuffer(payload, dtype=np.uint8)
            ids.append(m.arbitration_id)
            dlcs.append(m.dlc)
        if timestamp is None:
            stamps = {m.timestamp for m in msgs}
            if len(stamps) > 1:
                raise ValueError("the frames of a burst share one timestamp")
            timestamp = stamps.pop() if stamps else 0.0
        return cls(ids, dlcs, data, timestamp)
