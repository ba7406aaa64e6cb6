"""A fake clock and a bus whose frames arrive at scripted times (the runner tests' bus)."""

from __future__ import annotations

import can


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class ScriptedBus:
    """Frames that arrive at scripted times, ``timestamp`` = arrival; ``recv`` advances the
    fake clock to a frame's arrival or the end of its timeout. With ``echo``, a sent frame
    comes back to the sender at once (as udp_multicast does)."""

    def __init__(self, clock: FakeClock, echo: bool = False) -> None:
        self.clock = clock
        self.echo = echo
        self.pending: list[tuple[float, can.Message]] = []

    def arrive(self, t: float, frame: can.Message | int) -> None:
        """``frame`` (a message, or a frame ID for an empty one) arrives at ``t``."""
        msg = can.Message(arbitration_id=frame) if isinstance(frame, int) else frame
        msg.timestamp = t
        self.pending.append((t, msg))
        self.pending.sort(key=lambda p: p[0])

    def recv(self, timeout: float | None = None) -> can.Message | None:
        now = self.clock.t
        if self.pending and self.pending[0][0] <= now + (timeout or 0.0):
            t, msg = self.pending.pop(0)
            self.clock.t = max(now, t)
            return msg
        self.clock.t = now + (timeout or 0.0)
        return None

    def send(self, msg: can.Message) -> None:
        if self.echo:
            self.arrive(self.clock.t, msg.arbitration_id)
