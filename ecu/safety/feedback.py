"""Command-feedback monitor: do the actuators do what the ECU commanded, and is anyone
else commanding them?

Two checks, both kept apart from the controller (opendbc style: small rules, exhaustively
tested at their boundaries).

**Controls mismatch.** The motor and steering units report what they actually do
(``MCU_*_Status`` torque, ``STU_*_Status`` actuator angle, decoded into
``Sensors.torque_nm`` / ``Sensors.steer_rad``). A sound actuator is a rate-limited
first-order lag (``plant.actuators``; the ECU's calibration carries its time constants):
its output is a weighted average of the commands it received, each step moving
monotonically towards the latest. So at any time its output lies within the hull
(min..max) of the commands sent over the last ``window_cycles`` cycles (together with
the commands before, whose weight after ``window_cycles`` periods is below
exp(-window / tau) = exp(-5) = 0.7 % for the slowest unit, the 100 ms steering), whatever
its time constant between "ideal" and the calibrated lag, with or without the rate
limit. The monitor flags a wheel whose reported value lies further than the tolerance
outside that hull:

* torque: ``torque_tol_nm`` = 100 Nm (8 % of the 1250 Nm limit, 1000 LSB of the status
  signal);
* steering: ``steer_tol_rad`` = 1.0 deg (two per-period rate steps, 100 LSB).

A cycle with any flagged wheel is a mismatch cycle. Persistence, counted in consecutive
mismatch cycles (one healthy cycle resets it): ``degraded_after_cycles`` = 3 (30 ms)
gives DEGRADED, ``safe_after_cycles`` = 10 (100 ms) gives SAFE with reason
``command_feedback`` (``ecu.modes``). The cycle that enters SAFE is therefore the 10th
consecutive mismatch: at the boundary, 9 mismatches in a row followed by a healthy cycle
never reach SAFE. The check runs only on cycles with fresh sensor data.

**Foreign sender on the ECU's own command IDs.** Every command frame the ECU receives
is compared byte for byte with the last ``echo_depth`` frames it sent with that ID.
A match is its own frame heard back (python-can ``udp_multicast`` loops a sender's
datagrams back to it; SocketCAN and the virtual bus do not, so there the count is 0);
anything else was sent by another node: counted as ``foreign_command_frames`` (those
with a valid E2E CRC apart, as ``foreign_command_frames_valid_e2e``: they could be
accepted by an actuator) with the time of the first. The detection works the same on
every transport because it never relies on hearing its own frames, only on a frame it
did not send. It is reported, not acted on: whether the actuators followed the foreign
frames is what the mismatch check judges.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import can
import numpy as np
from numba import njit

import dbc
from dbc.codec import command_specs
from dbc.e2e import crc8_from_register


@dataclass(frozen=True)
class FeedbackConfig:
    torque_tol_nm: float = 100.0
    steer_tol_rad: float = math.radians(1.0)
    window_cycles: int = 50  # 0.5 s = 5 x the slowest actuator time constant (steer 0.1 s)
    degraded_after_cycles: int = 3
    safe_after_cycles: int = 10
    echo_depth: int = 8  # own frames remembered per command ID


@njit(cache=True)
def _max_excess(ring: np.ndarray, rows: int, measured: np.ndarray) -> float:
    """Largest distance of ``measured`` outside the per-wheel hull (min..max) of the first
    ``rows`` rows of ``ring``, 0 inside; NaN when any operand is NaN (as numpy's
    minimum/maximum propagate it). The loop form of ``CommandFeedbackMonitor._excess``
    followed by ``max()`` (tested equal)."""
    worst = 0.0
    nan = False
    for w in range(ring.shape[1]):
        lo = ring[0, w]
        hi = lo
        for r in range(1, rows):
            v = ring[r, w]
            if v != v:
                nan = True
            elif v < lo:
                lo = v
            elif v > hi:
                hi = v
        if lo != lo:
            nan = True
        m = measured[w]
        below = lo - m
        above = m - hi
        if below != below or above != above:
            nan = True
        e = below if below > above else above
        if e > worst:
            worst = e
    return np.nan if nan else worst


@njit(cache=True)
def _note_and_excess(torque_ring: np.ndarray, steer_ring: np.ndarray, k: int,
                     sent_torque: np.ndarray, sent_steer: np.ndarray,
                     torque: np.ndarray, steer: np.ndarray) -> tuple[float, float]:
    """Store the commands sent as ring row ``k`` (mod its length), then ``_max_excess`` of
    the torque and steering measurements over the rows filled: ``note_commands`` and the
    two maxima of ``check`` in one compiled call (tested equal)."""
    n = torque_ring.shape[0]
    i = k % n
    for w in range(4):
        torque_ring[i, w] = sent_torque[w]
        steer_ring[i, w] = sent_steer[w]
    rows = k + 1 if k + 1 < n else n
    return (_max_excess(torque_ring, rows, torque), _max_excess(steer_ring, rows, steer))


OK, SUSPECT, FAULT = 0, 1, 2
"""Verdict levels: within tolerance (or not yet persistent); DEGRADED; SAFE."""


class CommandFeedbackMonitor:
    """Compares actuator status with the commands sent, and watches for foreign senders."""

    def __init__(self, config: FeedbackConfig | None = None) -> None:
        self.config = config or FeedbackConfig()
        n = self.config.window_cycles
        self._torque = np.zeros((n, 4))  # ring of what the actuators were sent, per cycle
        self._steer = np.zeros((n, 4))
        self._k = 0
        self.consecutive = 0
        self.mismatch_cycles = 0
        self.max_torque_excess_nm = 0.0
        self.max_steer_excess_rad = 0.0
        self.first_mismatch_s: float | None = None
        self._own: dict[int, deque[bytes]] = {
            s.frame_id: deque(maxlen=self.config.echo_depth) for s in command_specs()
        }
        self._crc_register = {s.frame_id: s.crc_register for s in command_specs()}
        self.own_echoes = 0
        self.foreign_command_frames = 0
        self.foreign_command_frames_valid_e2e = 0
        self.first_foreign_s: float | None = None

    # --- controls mismatch ---------------------------------------------------------------
    def note_commands(self, torque_nm: np.ndarray, steer_rad: np.ndarray) -> None:
        """What the actuators hold as their demand this cycle (the last frames sent)."""
        i = self._k % self.config.window_cycles
        self._torque[i] = torque_nm
        self._steer[i] = steer_rad
        self._k += 1

    def _excess(self, ring: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """Per wheel, how far ``measured`` lies outside the hull of the commands in the
        window (the readable form; ``check`` uses its compiled maximum, ``_max_excess``)."""
        rows = ring[: min(self._k, len(ring))] if self._k else ring[:1]
        lo, hi = rows.min(axis=0), rows.max(axis=0)
        return np.maximum(np.maximum(lo - measured, measured - hi), 0.0)

    def check(self, torque_nm: np.ndarray, steer_rad: np.ndarray, now: float) -> int:
        """Judge one cycle's reported actuator values; returns OK, SUSPECT or FAULT."""
        rows = min(self._k, len(self._torque)) if self._k else 1
        t_max = _max_excess(self._torque, rows, np.asarray(torque_nm, dtype=float))
        s_max = _max_excess(self._steer, rows, np.asarray(steer_rad, dtype=float))
        return self._judge(t_max, s_max, now)

    def note_and_check(self, sent_torque_nm: np.ndarray, sent_steer_rad: np.ndarray,
                       torque_nm: np.ndarray, steer_rad: np.ndarray, now: float) -> int:
        """``note_commands(sent...)`` then ``check(torque_nm, steer_rad, now)`` by one
        compiled call (tested equal)."""
        t_max, s_max = _note_and_excess(
            self._torque, self._steer, self._k,
            np.asarray(sent_torque_nm, dtype=float), np.asarray(sent_steer_rad, dtype=float),
            np.asarray(torque_nm, dtype=float), np.asarray(steer_rad, dtype=float))
        self._k += 1
        return self._judge(t_max, s_max, now)

    def _judge(self, t_max: float, s_max: float, now: float) -> int:
        """One cycle's verdict from its largest excesses (the persistence rules)."""
        cfg = self.config
        self.max_torque_excess_nm = max(self.max_torque_excess_nm, t_max)
        self.max_steer_excess_rad = max(self.max_steer_excess_rad, s_max)
        # not (x <= tol) so a NaN report counts as a mismatch
        if not (t_max <= cfg.torque_tol_nm and s_max <= cfg.steer_tol_rad):
            self.consecutive += 1
            self.mismatch_cycles += 1
            if self.first_mismatch_s is None:
                self.first_mismatch_s = now
        else:
            self.consecutive = 0
        if self.consecutive >= cfg.safe_after_cycles:
            return FAULT
        if self.consecutive >= cfg.degraded_after_cycles:
            return SUSPECT
        return OK

    # --- foreign sender ------------------------------------------------------------------
    def note_sent(self, frame: can.Message) -> None:
        own = self._own.get(frame.arbitration_id)
        if own is not None:
            own.append(bytes(frame.data))

    def heard(self, msg: can.Message, now: float) -> None:
        """A received frame with one of the ECU's command IDs: own echo or foreign."""
        own = self._own.get(msg.arbitration_id)
        if own is None or msg.is_extended_id:
            return
        data = bytes(msg.data)
        if data in own:
            self.own_echoes += 1
            return
        self.foreign_command_frames += 1
        if self.first_foreign_s is None:
            self.first_foreign_s = now
        if len(data) >= 2 and crc8_from_register(
            self._crc_register[msg.arbitration_id], memoryview(data)[1:]
        ) == data[0]:
            self.foreign_command_frames_valid_e2e += 1

    def summary(self) -> dict:
        """The monitor's findings as plain JSON values."""
        return {
            "feedback_mismatch_cycles": self.mismatch_cycles,
            "feedback_first_mismatch_s": self.first_mismatch_s,
            "feedback_max_torque_excess_nm": self.max_torque_excess_nm,
            "feedback_max_steer_excess_deg": math.degrees(self.max_steer_excess_rad),
            "foreign_command_frames": self.foreign_command_frames,
            "foreign_command_frames_valid_e2e": self.foreign_command_frames_valid_e2e,
            "foreign_first_seen_s": self.first_foreign_s,
            "own_command_echoes": self.own_echoes,
        }


COMMAND_IDS = dbc.COMMAND_FRAME_IDS
