"""The real-time plant process loop: the car, its sensor units and actuator units on the bus.

Sim time is wall (monotonic) time since start. A :class:`plant.core.PlantCore` does the
work (integrate to each command frame's arrival and to each 10 ms publication instant,
encode the sensor frames there); this loop owns the clock, the bus and the row file.

A real actuator unit takes its frames by interrupt; this process may be held up (the
machine deschedules it) while frames queue in its socket. So a frame's arrival is the
bus's receive stamp, not the moment the process read it (:class:`dbc.bus.ArrivalStamps`), and
before each publication every frame already queued is taken, each at its arrival: the
car and the command timeout then run as if the process had never been held up.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import can

import dbc
from dbc.bus import ArrivalStamps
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
        stamp_clock: Callable[[], float] | None = time.time,
    ) -> None:
        self.bus = bus
        self.period_s = period_s
        self.clock = clock
        # the clock of the bus's receive stamps (None: the bus has no usable ones)
        self.arrivals = ArrivalStamps(clock, stamp_clock)
        self._held: tuple[float, can.Message] | None = None  # read early: arrived later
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

    def _take_commands_until(self, t_pub: float) -> None:
        """Take every command frame that arrived by ``t_pub``, each at its arrival.

        Waits for frames until ``t_pub``, then reads what is still queued (a process
        held up past ``t_pub`` finds its frames there). The first frame read that
        arrived after ``t_pub`` ends it: a command frame is kept for the next
        publication (it must not act before it arrived), any other is dropped.
        """
        if self._held is not None:
            if self._held[0] > t_pub:
                return
            t_held, held = self._held
            self._held = None
            self.core.receive(held, t_held - self._t0, t_held)
        bus, arrivals, commands = self.bus, self.arrivals, dbc.COMMAND_FRAME_IDS
        while True:
            t_call = self.clock()
            remaining = t_pub - t_call
            msg = bus.recv(timeout=max(remaining, 0.0))
            if msg is None:
                arrivals.empty(t_call)
                if remaining <= 0.0:
                    return
                continue
            # a frame queued before the run began counts from its start, as before
            t_arrival = max(arrivals.arrival(msg), self._t0)
            if t_arrival > t_pub:
                if msg.arbitration_id in commands:
                    self._held = (t_arrival, msg)
                return
            if msg.arbitration_id in commands:
                self.core.receive(msg, t_arrival - self._t0, t_arrival)

    def run(self, duration_s: float | None = None) -> None:
        """Publish every period until ``duration_s`` of sim time or stop()."""
        self.core.warm_up()
        self._t0 = self.clock()
        k = 0
        while not self._stop:
            t_pub = self._t0 + k * self.period_s
            if duration_s is not None and t_pub - self._t0 > duration_s + 1e-9:
                break
            self._take_commands_until(t_pub)
            self.core.integrate_to(k * self.period_s, t_pub)
            if self.clock() - t_pub > 0.5 * self.period_s:
                self.late_publications += 1
            self._publish(t_pub)
            k += 1

    def summary(self) -> dict:
        return self.core.summary() | {"frames_sent": self.frames_sent,
                                      "late_publications": self.late_publications,
                                      "arrival_stamp_fallbacks": self.arrivals.fallbacks}

    def close(self, stats_path: Path | None, extra: dict | None = None) -> None:
        if self._truth is not None:
            self._truth.close()
        if self._rows_file is not None:
            self._rows_file.close()
        if stats_path is not None:
            stats_path.write_text(json.dumps(self.summary() | (extra or {}), indent=2))
