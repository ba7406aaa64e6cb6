"""The actuator units' command intake: E2E, raw-unit limits and command timeout.

Every command frame passes the dbc receive checks (length, CRC, counter, range,
freshness) and the raw-unit magnitude and rate limits against the last accepted
command of the same frame, as real actuator controllers check them. The limits are
rates: after k periods without an accepted frame (a lost or corrupted one, a burst
loss, a stuck counter), the allowance is k per-period steps, with no cap
(``dbc.limits.periods_between``), so the sender's valid commands are accepted again
after any gap. A rejected frame is counted and ignored (the actuator keeps its last
demand) and changes nothing else: neither the alive-counter reference nor the rate
reference moves, so a spoofed frame cannot make the real sender's next frame look out
of sequence. When no valid command
has arrived for ``timeout_s``, the actuators fail safe: the torque demand ramps to
zero at the rate limit, and the steering holds its current angle. Times are frames'
arrivals and the instants the car is integrated to, as the caller gives them (the
real-time plant: the bus's receive stamps, docs/plant.md), else the clock's.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence

import can
import numpy as np

import dbc
from dbc import limits
from dbc.codec import command_values
from dbc.command_unpack import command_applier


class CommandIntake:
    """Turns received command frames into actuator demands, or a fail-safe demand."""

    def __init__(
        self, timeout_s: float = 0.05, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.receiver = dbc.CommandReceiver(clock=clock)
        self.timeout_s = timeout_s
        self.clock = clock
        self.limit_violations: Counter[str] = Counter()
        self._last_raw: dict[int, tuple[int, ...]] = {}  # raw values, dbc.command_values
        # per command ID: the raw limits and the actuator of each signal, in its order
        self._signals = {
            fid: (limits.command_signal_limits(names := dbc.command_signal_names(fid)),
                  limits.command_targets(names))
            for fid in dbc.COMMAND_FRAME_IDS
        }
        self._last_t: dict[int, float] = {}
        # per command ID: limits.apply_command_values of its targets, compiled
        self._appliers = {fid: command_applier(fid) for fid in dbc.COMMAND_FRAME_IDS}
        self._judging: tuple[float, tuple[tuple[int, int], ...]] = (0.0, ())
        self._judged: tuple[int, ...] = ()
        self.torque_nm = np.zeros(4)  # demands as last accepted, per wheel
        self.steer_rad = np.zeros(4)
        self.last_valid_s: float | None = None
        self.failsafe = False
        self.failsafe_entries = 0
        self.commands_applied = 0
        # counts the changes of the demands (a frame applied, a fail-safe step): equal
        # counts, equal demands
        self.demand_version = 0

    def feed(self, msg: can.Message, now: float | None = None) -> bool:
        """Check one frame; returns True when it changed the actuator demands.

        ``now``: the frame's arrival on the intake's clock (None: read the clock), the
        time its freshness, rate allowance and the command timeout are reckoned from.

        The frame is judged completely before anything moves: the receive checks first
        (a corrupted frame is an E2E reject, not a limit violation), then the raw-unit
        limits against the last accepted frame of that ID, as a veto inside the
        receiver's check, so a frame that fails any of them leaves the receiver's
        alive-counter reference, the rate reference and the demands as they were.
        Only a frame that passes all of them changes the demands of its own actuators.

        The frame the receiver accepts within the limits is taken in one pass
        (``CommandReceiver.accept_within_limits``); every other frame goes through
        ``feed_reference``, which finds and counts its reason (tested equal to
        ``feed_reference`` for every frame).
        """
        fid = msg.arbitration_id
        signals = self._signals.get(fid)
        if signals is None:
            return False
        now = self.clock() if now is None else now
        raw = self.receiver.accept_within_limits(msg, now, self._last_raw.get(fid),
                                                 self._last_t.get(fid, now))
        if raw is None:
            return self.feed_reference(msg, now)
        self._judging = (now, signals[0])
        self._judged = raw
        self._apply(fid, raw, signals[1], now)
        return True

    def feed_all(self, msgs: Sequence[can.Message]) -> int:
        """``feed`` each frame of ``msgs`` in order, in one call (the look-ups ``feed``
        makes per frame made once): the same verdicts, counts and demands (tested
        equal). Returns how many frames changed the demands."""
        signals_of = self._signals
        rx = self.receiver
        accepting = rx._accepting
        last_raw = self._last_raw
        last_t = self._last_t
        clock = self.clock
        apply = self._apply
        changed = 0
        for msg in msgs:
            fid = msg.arbitration_id
            signals = signals_of.get(fid)
            if signals is None:
                continue
            now = clock()
            raw = None
            entry = accepting.get(fid)
            if entry is not None:
                try:
                    raw = entry[0](rx, entry[1], msg, now, last_raw.get(fid),
                                   last_t.get(fid, now))
                except Exception:
                    raw = None
            if raw is None:
                changed += self.feed_reference(msg, now)
                continue
            self._judging = (now, signals[0])
            self._judged = raw
            apply(fid, raw, signals[1], now)
            changed += 1
        return changed

    def feed_reference(self, msg: can.Message, now: float | None = None) -> bool:
        """``feed`` through the receiver's ``feed`` with the limits as its veto (readable;
        the oracle of ``feed``). ``now``: the clock's time (None: read it)."""
        signals = self._signals.get(msg.arbitration_id)
        if signals is None:
            return False
        now = self.clock() if now is None else now
        self._judging = (now, signals[0])
        if not self.receiver.feed(msg, now=now, veto=self._judge).accepted:
            return False
        self._apply(msg.arbitration_id, self._judged, signals[1], now)
        return True

    def _apply(self, fid: int, raw: tuple[int, ...], targets: tuple[tuple[bool, int], ...],
               now: float) -> None:
        """An accepted frame's raw values become the demands of its actuators and the
        rate reference of its ID; the command timeout starts again."""
        self._last_raw[fid] = raw
        self._last_t[fid] = now
        self._appliers[fid](raw, self.torque_nm, self.steer_rad)  # apply_command_values
        self.last_valid_s = now
        self.failsafe = False
        self.commands_applied += 1
        self.demand_version += 1

    def _judge(self, msg: can.Message) -> str | None:
        """The limit verdict on an E2E-valid frame (None: within limits) at the time and
        with the limits ``feed`` set in ``_judging``; changes nothing but the violation
        count. The decoded raw values are left in ``_judged``."""
        raw = command_values(msg)
        if raw is None:
            return "undecodable"
        now, signal_limits = self._judging
        fid = msg.arbitration_id
        periods = limits.periods_between(now - self._last_t.get(fid, now))
        reason = limits.check_command_values(raw, self._last_raw.get(fid), signal_limits,
                                             periods)
        if reason is not None:
            self.limit_violations[reason] += 1
            return reason
        self._judged = raw
        return None

    def demands(
        self, actual_steer_rad: Callable[[], np.ndarray], dt_s: float,
        now: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The demands for the next ``dt_s`` of the car, with the timeout fail-safe.

        The timeout is judged at ``now`` (the instant the car is integrated to, on the
        intake's clock; None: read the clock) against the arrival of the last valid
        frame: timed out when ``now - last_valid_s > timeout_s`` (a gap of exactly the
        timeout is not). ``actual_steer_rad`` is called only when the fail-safe starts, to
        hold the steering where it is at that instant.
        """
        now = self.clock() if now is None else now
        timed_out = self.last_valid_s is not None and now - self.last_valid_s > self.timeout_s
        if timed_out:
            if not self.failsafe:
                self.failsafe = True
                self.failsafe_entries += 1
                self.steer_rad = np.array(actual_steer_rad(), dtype=float)
            step = limits.TORQUE_RATE_NM_PER_PERIOD * dt_s / limits.CONTROL_PERIOD_S
            magnitude = np.maximum(np.abs(self.torque_nm) - step, 0.0)
            self.torque_nm = np.sign(self.torque_nm) * magnitude
            self.demand_version += 1
        return self.torque_nm, self.steer_rad
