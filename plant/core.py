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
from collections.abc import Callable
from typing import Any, Protocol

import can
import numpy as np

import dbc
from dbc.types import Sensors
from plant.intake import CommandIntake

RowSink = Callable[[dict], None]

# Tolerance of "at or after" in internal steps: a target within this share of a step of a
# boundary is on it (float error), so ceil() never adds a whole step to an on-grid target.
_STEP_TOL = 1e-6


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


class PlantCore:
    """A :class:`Plant` with its command intake (E2E, limits, fail-safe) and sensor encoder."""

    def __init__(
        self,
        plant: PlantModel,
        clock: Callable[[], float] = time.monotonic,
        command_timeout_s: float = 0.05,
        on_row: RowSink | None = None,
    ) -> None:
        self.plant = plant
        self.intake = CommandIntake(timeout_s=command_timeout_s, clock=clock)
        self.encoder = dbc.SensorEncoder()
        # the plant's flat sensor vector when it has one (the native plant: one compiled
        # path from state to frames), else its Sensors (an FMU)
        self._sensor_vector = getattr(plant, "sensor_vector", None)
        self.on_row = on_row
        self.frames_encoded = 0

    def warm_up(self) -> None:
        """Build the codec's tables and the truth cache off the schedule.

        A throw-away encoder is used, so the alive counters still start at 0 on the bus.
        """
        dbc.SensorEncoder().encode(self.plant.sensors())
        self.plant.truth()

    def integrate_to(self, t_sim_s: float) -> None:
        """Advance the car to the first internal step boundary at or after ``t_sim_s``."""
        plant = self.plant
        n = math.ceil((t_sim_s - plant.t) / plant.dt - _STEP_TOL)
        if n <= 0:
            return
        torque, steer = self.intake.demands(self._actual_steer, n * plant.dt)
        plant.command(torque_nm=torque, steer_rad=steer)
        plant.advance(n * plant.dt)

    def receive(self, msg: can.Message, t_sim_s: float) -> None:
        """A command frame arriving at ``t_sim_s``: the car runs up to then, then the intake
        judges the frame (it acts from the next internal step on)."""
        self.integrate_to(t_sim_s)
        self.intake.feed(msg)

    def receive_all(self, msgs: list[can.Message], t_sim_s: float) -> None:
        """``receive`` each frame of a burst arriving together at ``t_sim_s``: the car
        runs up to then once (the later calls' integration is empty), then the intake
        judges the frames in order (tested equal)."""
        self.integrate_to(t_sim_s)
        feed = self.intake.feed
        for msg in msgs:
            feed(msg)

    def publish(self, t_mono_s: float) -> list[can.Message]:
        """The sensor frames of the current state; records the truth row of this instant."""
        vector = self._sensor_vector
        if vector is not None:
            frames = self.encoder.encode_vector(vector())
        else:
            frames = self.encoder.encode(self.plant.sensors())
        self.frames_encoded += len(frames)
        if self.on_row is not None:
            row: dict = {"t_mono_s": t_mono_s, "t_s": self.plant.t,
                         "failsafe": self.intake.failsafe}
            row.update(self.plant.truth())
            self.on_row(row)
        return frames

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
