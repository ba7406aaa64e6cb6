"""The plant side of one run, clocked by its caller: car, actuator intake, sensor frames, records.

One implementation for the real-time plant process (:mod:`plant.node`) and the lockstep
engine, so both integrate to time, take commands and publish the same way. The car is
integrated "just in time" in whole internal steps: up to the first step boundary at or
after a command frame's arrival (a command never acts before it arrived: a zero-order
hold at the internal step), and up to each publication instant, where the sensor frames
of the state at exactly that instant are encoded.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol, overload

import can
import numpy as np

import dbc
from dbc.burst import FrameBurst
from dbc.rowstream import RowStreamWriter
from dbc.types import Sensors
from plant.intake import CommandIntake

RowSink = Callable[[dict], None]

# Tolerance of "at or after" in internal steps: a target within this share of a step of a
# boundary is on it (float error), so ceil() never adds a whole step to an on-grid target.
_STEP_TOL = 1e-6


class RowTable(Sequence[dict]):
    """Records of one fixed layout kept as float64 columns, in blocks of rows.

    A long run keeps no Python object per row (a row is a slice of a preallocated block;
    a 10 min run's plant truth is 60 000 x 92 floats). ``new_row`` hands out the next row
    to fill; ``column`` gives a field over all rows; ``table[i]`` is row i as a dict of
    the layout's fields (scalars as ``float``, or ``bool`` for the ``bools`` fields, the
    wider fields as arrays), for readers of rows.
    """

    def __init__(self, layout: Sequence[tuple[str, int]], bools: Sequence[str] = (),
                 block_rows: int = 4096) -> None:
        self.layout = tuple(layout)
        self._slices: dict[str, tuple[int, int]] = {}
        i = 0
        for name, width in self.layout:
            self._slices[name] = (i, width)
            i += max(width, 1)
        self.width = i
        self._bools = frozenset(bools)
        self._block_rows = block_rows
        self._blocks: list[np.ndarray] = []
        self._n = 0

    @classmethod
    def from_values(cls, layout: Sequence[tuple[str, int]], values: np.ndarray,
                    bools: Sequence[str] = ()) -> RowTable:
        """A table over an (n, width) float64 array of rows (one block, no copy), e.g.
        a row stream read back (``dbc.rowstream.read``)."""
        table = cls(layout, bools=bools, block_rows=max(1, values.shape[0]))
        if values.ndim != 2 or values.shape[1] != table.width:
            raise ValueError(f"rows of width {table.width} expected, got {values.shape}")
        if values.shape[0]:
            table._blocks = [np.asarray(values, dtype=float)]
            table._n = values.shape[0]
        return table

    def new_row(self) -> np.ndarray:
        """The next row (uninitialised: the caller fills every field)."""
        i = self._n % self._block_rows
        if i == 0:
            self._blocks.append(np.empty((self._block_rows, self.width)))
        self._n += 1
        return self._blocks[-1][i]

    def __len__(self) -> int:
        return self._n

    def values(self) -> np.ndarray:
        """Every row as one (n, width) array (a copy)."""
        if not self._blocks:
            return np.empty((0, self.width))
        return np.concatenate(self._blocks)[: self._n]

    def column(self, name: str) -> np.ndarray:
        """Field ``name`` of every row: shape (n,) for a scalar, (n, width) otherwise."""
        start, width = self._slices[name]
        parts = [b[:, start : start + max(width, 1)] for b in self._blocks]
        col = np.concatenate(parts)[: self._n] if parts else np.empty((0, max(width, 1)))
        return col[:, 0].copy() if width == 0 else col

    @overload
    def __getitem__(self, index: int) -> dict: ...

    @overload
    def __getitem__(self, index: slice) -> list[dict]: ...

    def __getitem__(self, index: int | slice) -> dict | list[dict]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self._n))]
        if index < 0:
            index += self._n
        if not 0 <= index < self._n:
            raise IndexError("row index out of range")
        row = self._blocks[index // self._block_rows][index % self._block_rows]
        out: dict = {}
        for name, (start, width) in self._slices.items():
            if width:
                out[name] = row[start : start + width].copy()
            elif name in self._bools:
                out[name] = bool(row[start])
            else:
                out[name] = float(row[start])
        return out


class PlantModel(Protocol):
    """What the core uses of a car: the native :class:`plant.Plant` or an FMU behind it."""

    dt: float

    @property
    def t(self) -> float: ...

    @property
    def state(self) -> Any: ...  # .steer_actuator: the steering-actuator angles

    def command(self, torque_nm=None, steer_rad=None) -> None: ...

    def advance(self, duration_s: float) -> None: ...

    def sensors(self) -> Sensors: ...

    def truth(self) -> dict: ...


def truth_row_layout() -> tuple[tuple[str, int], ...]:
    """The layout of a truth row: publication time, plant time, fail-safe flag, then
    ``Plant.truth()`` (the keys of the dict rows ``on_row`` receives, in their order)."""
    from plant.sim import TRUTH_LAYOUT

    return (("t_mono_s", 0), ("t_s", 0), ("failsafe", 0), *TRUTH_LAYOUT)


def truth_table_for(plant: PlantModel) -> RowTable | None:
    """A truth-row table for ``plant``, or None when it cannot fill one (an FMU: its rows
    go to ``on_row`` as dicts)."""
    if not hasattr(plant, "truth_into"):
        return None
    return RowTable(truth_row_layout(), bools=("failsafe",))


class PlantCore:
    """A :class:`Plant` with its command intake (E2E, limits, fail-safe) and sensor encoder."""

    def __init__(
        self,
        plant: PlantModel,
        clock: Callable[[], float] = time.monotonic,
        command_timeout_s: float = 0.05,
        on_row: RowSink | None = None,
        truth_table: RowTable | RowStreamWriter | None = None,
    ) -> None:
        self.plant = plant
        self.intake = CommandIntake(timeout_s=command_timeout_s, clock=clock)
        self.encoder = dbc.SensorEncoder()
        # the plant's flat sensor vector when it has one (the native plant: one compiled
        # path from state to frames), else its Sensors (an FMU)
        self._sensor_vector = getattr(plant, "sensor_vector", None)
        self.on_row = on_row
        if truth_table is not None and tuple(truth_table.layout) != truth_row_layout():
            raise ValueError("truth_table must have the layout of truth_row_layout()")
        self.truth_table = truth_table
        self.frames_encoded = 0
        self._commanded_version = -1  # the intake's demand_version the car holds

    def warm_up(self) -> None:
        """Build the codec's tables, load the compiled sensor and truth paths (the
        plant's own ``warm_up`` where it has one) and fill the truth cache, off the
        schedule.

        A throw-away encoder is used, so the alive counters still start at 0 on the bus.
        """
        warm = getattr(self.plant, "warm_up", None)
        if warm is not None:
            warm()
        if self._sensor_vector is not None:
            dbc.SensorEncoder().encode_vector(self._sensor_vector())
        dbc.SensorEncoder().encode(self.plant.sensors())
        self.plant.truth()
        if self.truth_table is not None:
            self.plant.truth_into(np.empty(self.truth_table.width))  # type: ignore[attr-defined]

    def integrate_to(self, t_sim_s: float, t_clock_s: float | None = None) -> None:
        """Advance the car to the first internal step boundary at or after ``t_sim_s``.

        The command timeout is judged at ``t_clock_s``, the instant ``t_sim_s`` on the
        intake's clock (None: the clock's time now, as the lockstep engine has it set).
        """
        plant = self.plant
        n = math.ceil((t_sim_s - plant.t) / plant.dt - _STEP_TOL)
        if n <= 0:
            return
        intake = self.intake
        torque, steer = intake.demands(self._actual_steer, n * plant.dt, t_clock_s)
        if intake.demand_version != self._commanded_version:
            # the car holds the demands it was last commanded: re-commanding the same
            # ones changes nothing (the core is the car's only commander)
            plant.command(torque_nm=torque, steer_rad=steer)
            self._commanded_version = intake.demand_version
        plant.advance(n * plant.dt)

    def receive(self, msg: can.Message, t_sim_s: float, t_clock_s: float | None = None) -> None:
        """A command frame that arrived at ``t_sim_s`` (``t_clock_s`` on the intake's clock;
        None: the clock's time now): the car runs up to then, the command timeout judged
        at the arrival, then the intake judges the frame at its arrival (it acts from the
        next internal step on)."""
        self.integrate_to(t_sim_s, t_clock_s)
        self.intake.feed(msg, t_clock_s)

    def receive_all(self, msgs: list[can.Message], t_sim_s: float) -> None:
        """``receive`` each frame of a burst arriving together at ``t_sim_s``: the car
        runs up to then once (the later calls' integration is empty), then the intake
        judges the frames in order in one call (``CommandIntake.feed_all``; tested
        equal)."""
        self.integrate_to(t_sim_s)
        self.intake.feed_all(msgs)

    def publish(self, t_mono_s: float) -> list[can.Message]:
        """The sensor frames of the current state; records the truth row of this instant."""
        vector = self._sensor_vector
        if vector is not None:
            frames = self.encoder.encode_vector(vector())
        else:
            frames = self.encoder.encode(self.plant.sensors())
        self.frames_encoded += len(frames)
        self._record(t_mono_s)
        return frames

    def publish_burst(self, t_mono_s: float) -> FrameBurst:
        """``publish`` as one ``FrameBurst`` stamped ``t_mono_s`` (the same frames, counters
        and truth row; tested equal): the encoder's rows, valid until the next call."""
        vector = self._sensor_vector
        if vector is not None:
            burst = self.encoder.encode_vector_burst(vector())
        else:
            burst = FrameBurst.from_messages(self.encoder.encode(self.plant.sensors()), 0.0)
        burst.timestamp = t_mono_s
        self.frames_encoded += len(burst.ids)
        self._record(t_mono_s)
        return burst

    def _record(self, t_mono_s: float) -> None:
        """The truth row of this publication instant (to the table and/or ``on_row``)."""
        if self.truth_table is not None:
            r = self.truth_table.new_row()
            r[0] = t_mono_s
            r[1] = self.plant.t
            r[2] = self.intake.failsafe
            self.plant.truth_into(r[3:])  # type: ignore[attr-defined]
        if self.on_row is not None:
            row: dict = {"t_mono_s": t_mono_s, "t_s": self.plant.t,
                         "failsafe": self.intake.failsafe}
            row.update(self.plant.truth())
            self.on_row(row)

    def summary(self) -> dict:
        """The plant side's record of the run (the summary composes it with the ECU's)."""
        intake = self.intake
        return {
            "sim_time_s": self.plant.t,
            "frames_sent": self.frames_encoded,
            "commands_applied": intake.commands_applied,
            "limit_violations": int(sum(intake.limit_violations.values())),
            "limit_violation_reasons": dict(intake.limit_violations),
            "e2e_rejects": dict(intake.receiver.rejects),
            "failsafe_entries": intake.failsafe_entries,
            "failsafe_at_end": intake.failsafe,
        }

    def _actual_steer(self) -> np.ndarray:
        return self.plant.state.steer_actuator
