"""Opening the bus the same way in every process (python-can's ``can.Bus`` with CLI flags),
and the one rule both processes use for when a received frame arrived.

With no interface or channel given, python-can's own configuration (``~/.canrc``,
``CAN_INTERFACE``/``CAN_CHANNEL``) applies, as python-can users expect.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable

import can

from dbc.validate import InputError


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """The --interface/--channel/--bus-kwargs flags of ``python -m ecu`` and ``python -m plant``."""
    parser.add_argument("--interface", help="python-can interface (default: python-can config)")
    parser.add_argument("--channel", help="python-can channel")
    parser.add_argument("--bus-kwargs", default="{}", help="extra can.Bus keyword arguments (JSON)")


def open_bus(args: argparse.Namespace) -> can.BusABC:
    """``can.Bus`` from the flags of :func:`add_bus_arguments`; a bus that cannot be opened
    (bad kwargs, unknown interface, missing device) is an ``InputError``."""
    try:
        kwargs = json.loads(args.bus_kwargs)
    except ValueError as exc:
        raise InputError(f"--bus-kwargs: not JSON ({exc})") from None
    if not isinstance(kwargs, dict):
        raise InputError("--bus-kwargs: expected a JSON object")
    if args.interface:
        kwargs["interface"] = args.interface
    if args.channel:
        kwargs["channel"] = args.channel
    try:
        return can.Bus(**kwargs)
    except Exception as exc:  # python-can raises many kinds (CanError, OSError, ValueError)
        raise InputError(f"cannot open the bus {kwargs}: {exc}") from None


class SendCounter:
    """Counts the frames a bus really put on the wire: wraps the bus object's own ``send``
    (so a fault wrapper above it, which may drop or duplicate frames, is counted as what
    reached this bus). A send that raises is not counted."""

    def __init__(self, bus: can.BusABC) -> None:
        self.frames = 0
        inner = bus.send

        def send(msg: can.Message, timeout: float | None = None) -> None:
            inner(msg, timeout)
            self.frames += 1

        vars(bus)["send"] = send  # an instance attribute shadows the class method


STAMP_PLAUSIBLE_S = 1.0
"""How far outside the window it could have arrived in a receive stamp may lie and still be
taken as the arrival (clamped into the window); further out it is not a stamp of this
machine's clock (a bus without stamps gives 0.0) and the receive time is used instead."""


class ArrivalStamps:
    """The arrival of each received frame on the process clock, from the bus's receive stamp.

    python-can's ``socketcan`` and ``udp_multicast`` buses stamp a frame with the kernel's
    receive time (``SO_TIMESTAMPNS``: CLOCK_REALTIME, Unix time as ``time.time()``), taken
    when the frame reached the socket, however late the process reads it; ``virtual``
    stamps it with the sender's ``time.time()`` (no transit time). ``stamp_clock`` is the
    clock of the stamps: a stamp moves to ``clock`` by the two clocks' offset read at the
    receive. A frame cannot have arrived after it was read, nor before the previous frame
    (a socket queue is first in, first out) or the last time the queue was seen empty, so
    the arrival is clamped into that window. A stamp more than ``STAMP_PLAUSIBLE_S``
    outside it, or ``stamp_clock=None`` (a bus with no usable stamps), gives the receive
    time instead: counted in ``fallbacks``.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic,
                 stamp_clock: Callable[[], float] | None = time.time) -> None:
        self.clock = clock
        self.stamp_clock = stamp_clock
        self.fallbacks = 0
        self._floor = clock()  # frames read from here on arrived no earlier than this

    def empty(self, t: float) -> None:
        """The receive queue was seen empty at ``t`` (a receive begun then found nothing)."""
        self._floor = max(self._floor, t)

    def arrival(self, msg: can.Message) -> float:
        """The arrival of ``msg``, just read, on ``clock``."""
        t_read = self.clock()
        stamp_clock = self.stamp_clock
        floor = self._floor
        if stamp_clock is None:
            t = t_read
        else:
            t = msg.timestamp - (stamp_clock() - t_read)
            if (math.isfinite(t) and floor - STAMP_PLAUSIBLE_S <= t
                    <= t_read + STAMP_PLAUSIBLE_S):
                t = min(max(t, floor), t_read)
            else:
                self.fallbacks += 1
                t = t_read
        self._floor = max(floor, t)
        return t
