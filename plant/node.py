"""The real-time plant process loop: the car, its sensor units and actuator units on the bus.

Sim time is wall (monotonic) time since start. A :class:`plant.core.PlantCore` does the
work (integrate to each command frame's arrival and to each 10 ms publication instant,
encode the sensor frames there); this loop owns the clock, the bus and the row file.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import can

import dbc
from dbc.rowstream import RowStreamWriter
from plant.core import PlantCore, PlantModel, truth_row_layout, truth_table_for


def _jsonable(value: object) -> object:
    tolist = getattr(value, "tolist", None)
    return tolist() if tolist is not None else value


class PlantNode:
    """Runs a :class:`plant.Plant` (or an FMU behind its seam) in real time against a bus."""

    def __init__(
        self,
        plant: PlantModel,
        bus: can.BusABC,
        period_s: float = 0.010,
        command_timeout_s: float = 0.05,
        clock: Callable[[], float] = time.monotonic,
        rows_path: Path | None = None,
    ) -> None:
        self.bus = bus
        self.period_s = period_s
        self.clock = clock
        # Rows are streamed (written each 0.5 s, after the publication's frames are sent) so
        # a killed process still leaves its record: a row stream of the truth rows
        # (``dbc.rowstream``), or for a plant without a flat truth row (an FMU) JSON lines
        # beside it (``<rows_path stem>.jsonl``).
        self._truth: RowStreamWriter | None = None
        self._rows_file = None
        if rows_path is not None and truth_table_for(plant) is not None:
            self._truth = RowStreamWriter(rows_path, truth_row_layout())
        elif rows_path is not None:
            self._rows_file = open(rows_path.with_suffix(".jsonl"), "w")  # noqa: SIM115
        self.core = PlantCore(plant, clock=clock, command_timeout_s=command_timeout_s,
                              on_row=self._write_row if self._rows_file is not None else None,
                              truth_table=self._truth)
        self.plant = plant
        self.intake = self.core.intake
        self.frames_sent = 0
        self.late_publications = 0
        self._stop = False
        self._t0 = 0.0

    def stop(self, *_args: object) -> None:
        self._stop = True

    def _write_row(self, row: dict) -> None:
        assert self._rows_file is not None
        self._rows_file.write(json.dumps({k: _jsonable(v) for k, v in row.items()}) + "\n")
        if round(self.plant.t * 100) % 50 == 0:
            self._rows_file.flush()

    def _publish(self, t_mono: float) -> None:
        for frame in self.core.publish(t_mono):
            self.bus.send(frame)
            self.frames_sent += 1
        if self._truth is not None:
            self._truth.flush_due()

    def run(self, duration_s: float | None = None) -> None:
        """Publish every period until ``duration_s`` of sim time or stop()."""
        self.core.warm_up()
        self._t0 = self.clock()
        k = 0
        while not self._stop:
            t_pub = self._t0 + k * self.period_s
            if duration_s is not None and t_pub - self._t0 > duration_s + 1e-9:
                break
            while True:
                remaining = t_pub - self.clock()
                if remaining <= 0.0:
                    break
                msg = self.bus.recv(timeout=remaining)
                if msg is not None and msg.arbitration_id in dbc.COMMAND_FRAME_IDS:
                    self.core.receive(msg, self.clock() - self._t0)
            self.core.integrate_to(k * self.period_s)
            if self.clock() - t_pub > 0.5 * self.period_s:
                self.late_publications += 1
            self._publish(t_pub)
            k += 1

    def summary(self) -> dict:
        return self.core.summary() | {"frames_sent": self.frames_sent,
                                      "late_publications": self.late_publications}

    def close(self, stats_path: Path | None, extra: dict | None = None) -> None:
        if self._truth is not None:
            self._truth.close()
        if self._rows_file is not None:
            self._rows_file.close()
        if stats_path is not None:
            stats_path.write_text(json.dumps(self.summary() | (extra or {}), indent=2))
