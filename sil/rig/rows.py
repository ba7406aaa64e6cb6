"""ECU cycle records of the lockstep engine as columns: ``ecu.node.cycle_row``, no dict a cycle.

A long run keeps its cycle records in float64 blocks (``plant.core.RowTable``) and four
lists of shared objects (mode, fallback, sensor faults, errors: the same few strings and
empty tuples each cycle), not a dict of lists per cycle (a 10 min run held about 1 GB that
way). ``rows[i]`` is the dict ``cycle_row`` makes for cycle i.

``cycle_row`` stays the definition: the first cycle of each kind (with or without
controller output, constraint polygons, commands) is checked equal to it, and should a
cycle ever differ (a field this table does not know), the table turns into a plain list
of ``cycle_row`` dicts for the rest of the run, so no record is ever lost or changed.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any, overload

import numpy as np

from dbc import rowstream
from ecu.cycle_record import (
    CYCLE_LAYOUT,
    MAX_POLYGON_VERTICES,  # noqa: F401  (also sil.rig.rows.MAX_POLYGON_VERTICES)
    MODE_CODES,
    REALTIME_LAYOUT,
    events_path,
    fill,
    text_fields,
)
from ecu.node import CycleResult, cycle_row
from plant.core import RowTable

_DIAG_SCALARS = ("lateral_error_m", "heading_error_rad", "ref_yaw_rate_rad_s", "s_m")
_MODE_NAMES = {code: name for name, code in MODE_CODES.items()}


class CycleRows(Sequence[dict]):
    """The ECU rows of one lockstep run (see the module docstring)."""

    def __init__(self) -> None:
        self._table = RowTable(CYCLE_LAYOUT)
        self._at = {name: self._table._slices[name][0] for name, _ in CYCLE_LAYOUT}
        self._modes: list[Any] = []
        self._fallbacks: list[Any] = []
        self._faults: list[Any] = []
        self._errors: list[Any] = []
        self._checked: set[tuple[bool, bool, bool]] = set()
        self._dicts: list[dict] | None = None  # the plain-list form, once a cycle differed
        self._realtime = False  # rows of the real-time ECU's stream (their extra fields)

    @classmethod
    def from_stream(cls, path: Path) -> CycleRows:
        """The real-time ECU's records (``ecu.cycle_record.CycleStream``): the row stream
        read as columns (every whole record) and its events file; ``rows[i]`` is the dict
        the ECU's JSON rows held (``cycle_row`` plus its receive and burst fields)."""
        layout, values = rowstream.read(path)
        if layout != REALTIME_LAYOUT:
            raise ValueError(f"{path}: not an ECU cycle stream of this layout")
        rows = cls()
        n = values.shape[0]
        table = RowTable.from_values(REALTIME_LAYOUT, values)
        rows._table = table
        rows._at = {name: table._slices[name][0] for name, _ in REALTIME_LAYOUT}
        rows._realtime = True
        codes = values[:, rows._at["mode"]]
        rows._modes = [_MODE_NAMES.get(int(c)) if c == c else None for c in codes.tolist()]
        text: list[Any] = [None] * n
        whole: dict[int, dict] = {}
        ev_path = events_path(path)
        lines = ev_path.read_text().splitlines() if ev_path.exists() else []
        marks: list[tuple[int, Any]] = []
        for k, line in enumerate(lines):
            try:
                ev = json.loads(line)
            except ValueError:
                if k == len(lines) - 1:  # cut short by a kill
                    break
                raise
            if "row" in ev:
                whole[int(ev["cycle"])] = ev["row"]
            else:
                t = ev["text"]
                marks.append((int(ev["cycle"]), None if t is None else
                              (t["fallback"], tuple(t["sensor_faults"]), tuple(t["errors"]))))
        for k, (start, value) in enumerate(marks):
            stop = marks[k + 1][0] if k + 1 < len(marks) else n
            text[start:stop] = [value] * max(0, min(stop, n) - start)
        rows._fallbacks = [None if t is None else t[0] for t in text]
        rows._faults = [None if t is None else t[1] for t in text]
        rows._errors = [None if t is None else t[2] for t in text]
        if any(i < n for i in whole):  # a cycle the record could not hold: the dict form
            rows._dicts = [whole.get(i) or rows[i] for i in range(n)]
            for i in range(n):
                if i in whole:
                    rows._dicts[i] |= rows._realtime_fields(i)
        return rows

    def _realtime_fields(self, index: int) -> dict:
        """The fields the real-time ECU adds to ``cycle_row``, as its JSON rows held them."""
        t = self._table
        row = t._blocks[index // t._block_rows][index % t._block_rows]
        at = self._at
        out: dict = {"rx_to_compute_ms": float(row[at["rx_to_compute_ms"]]),
                     "complete_burst": bool(row[at["complete_burst"]])}
        delay = float(row[at["injected_delay_ms"]])
        if delay == delay:
            out["injected_delay_ms"] = delay
            out["injected_at_s"] = float(row[at["injected_at_s"]])
        return out

    def append(self, result: CycleResult, t_release_s: float, t_sent_s: float,
               overran: bool) -> None:
        """Record one cycle, as ``cycle_row(result, t_release_s, t_sent_s, overran)``."""
        if self._dicts is not None:
            self._dicts.append(cycle_row(result, t_release_s, t_sent_s, overran))
            return
        try:
            kind = self._store(result, t_release_s, t_sent_s, overran)
        except (TypeError, ValueError):  # a value that is no number: the dict path
            kind = None
        if kind is None or kind not in self._checked:
            want = cycle_row(result, t_release_s, t_sent_s, overran)
            if kind is not None and self[len(self) - 1] == want:
                self._checked.add(kind)
            else:
                self._dicts = [self[i] for i in range(len(self) - 1)] + [want]

    def _store(self, result: CycleResult, t_release_s: float, t_sent_s: float,
               overran: bool) -> tuple[bool, bool, bool] | None:
        """Fill the next row; its kind, or None when it does not fit the layout."""
        r = self._table.new_row()
        r.fill(np.nan)  # fields a cycle lacks stay NaN
        self._modes.append(result.mode.value)
        text = text_fields(result)
        self._fallbacks.append(None if text is None else text[0])
        self._faults.append(None if text is None else text[1])
        self._errors.append(None if text is None else text[2])
        return fill(r, result, t_release_s, t_sent_s, overran)

    def __len__(self) -> int:
        return len(self._dicts) if self._dicts is not None else len(self._table)

    def column(self, name: str) -> np.ndarray | None:
        """A numeric field of every cycle as an array (NaN where a cycle lacks it), or None
        when the rows are plain dicts."""
        if self._dicts is not None:
            return None
        return self._table.column(name)

    @property
    def modes(self) -> list[Any]:
        return [r.get("mode") for r in self._dicts] if self._dicts is not None else self._modes

    @overload
    def __getitem__(self, index: int) -> dict: ...

    @overload
    def __getitem__(self, index: slice) -> list[dict]: ...

    def __getitem__(self, index: int | slice) -> dict | list[dict]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if self._dicts is not None:
            return self._dicts[index]
        t = self._table
        if index < 0:
            index += len(t)
        if not 0 <= index < len(t):
            raise IndexError("row index out of range")
        r = t._blocks[index // t._block_rows][index % t._block_rows]
        at = self._at
        row: dict = {
            "t_mono_s": float(r[at["t_mono_s"]]),
            "t_sent_s": float(r[at["t_sent_s"]]),
            "mode": self._modes[index],
            "overrun": bool(r[at["overrun"]]),
            "step_us": float(r[at["step_us"]]),
            "blocked": int(r[at["blocked"]]),
        }
        if r[at["has_output"]]:
            i = at["demand"]
            row["demand"] = r[i : i + 3].tolist()
            row["achieved"] = r[i + 3 : i + 6].tolist()
            row["f_alloc"] = r[i + 6 : i + 14].tolist()
            row["fz_hat"] = r[i + 14 : i + 18].tolist()
            i = at["solver_status"]
            row["solver_status"] = int(r[i])
            row["solver_iterations"] = int(r[i + 1])
            row["fallback"] = self._fallbacks[index]
            for k, name in enumerate(_DIAG_SCALARS):
                row[name] = float(r[i + 2 + k])
            row["steer_target_rad"] = r[i + 6 : i + 10].tolist()
            row["slip_angle_cmd_rad"] = r[i + 10 : i + 14].tolist()
            row["sensor_faults"] = list(self._faults[index])
            row["errors"] = list(self._errors[index])
            k = int(r[at["polygon_vertices"]])
            if k >= 0:
                i = at["polygons"]
                row["polygons"] = r[i : i + 8 * k].reshape(4, k, 2).tolist()
        if r[at["has_commands"]]:
            i = at["torque_cmd_nm"]
            row["torque_cmd_nm"] = r[i : i + 4].tolist()
            row["steer_cmd_rad"] = r[i + 4 : i + 8].tolist()
        if self._realtime:
            row |= self._realtime_fields(index)
        return row
