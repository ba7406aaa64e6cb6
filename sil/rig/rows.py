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

from collections.abc import Sequence
from typing import Any, overload

import numpy as np

from ecu.node import CycleResult, cycle_row
from plant.core import RowTable

MAX_POLYGON_VERTICES = 24  # per wheel; polygons with more take the dict path

_LAYOUT: tuple[tuple[str, int], ...] = (
    ("t_mono_s", 0), ("t_sent_s", 0), ("overrun", 0), ("step_us", 0), ("blocked", 0),
    ("has_output", 0), ("demand", 3), ("achieved", 3), ("f_alloc", 8), ("fz_hat", 4),
    ("solver_status", 0), ("solver_iterations", 0), ("lateral_error_m", 0),
    ("heading_error_rad", 0), ("ref_yaw_rate_rad_s", 0), ("s_m", 0),
    ("steer_target_rad", 4), ("slip_angle_cmd_rad", 4), ("polygon_vertices", 0),
    ("polygons", 4 * MAX_POLYGON_VERTICES * 2), ("has_commands", 0), ("torque_cmd_nm", 4),
    ("steer_cmd_rad", 4),
)
_DIAG_SCALARS = ("lateral_error_m", "heading_error_rad", "ref_yaw_rate_rad_s", "s_m")


class CycleRows(Sequence[dict]):
    """The ECU rows of one lockstep run (see the module docstring)."""

    def __init__(self) -> None:
        self._table = RowTable(_LAYOUT)
        self._at = {name: self._table._slices[name][0] for name, _ in _LAYOUT}
        self._modes: list[Any] = []
        self._fallbacks: list[Any] = []
        self._faults: list[Any] = []
        self._errors: list[Any] = []
        self._checked: set[tuple[bool, bool, bool]] = set()
        self._dicts: list[dict] | None = None  # the plain-list form, once a cycle differed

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
        at = self._at
        r[at["t_mono_s"]] = t_release_s
        r[at["t_sent_s"]] = t_sent_s
        r[at["overrun"]] = overran
        r[at["step_us"]] = result.step_us
        r[at["blocked"]] = result.blocked
        self._modes.append(result.mode.value)
        out = result.output
        fits = True
        has_poly = False
        if out is not None:
            d = out.diagnostics
            r[at["has_output"]] = 1.0
            i = at["demand"]
            r[i : i + 3] = d.demand
            r[i + 3 : i + 6] = d.achieved
            r[i + 6 : i + 14] = d.f_alloc
            r[i + 14 : i + 18] = d.fz_hat
            i = at["solver_status"]
            r[i] = d.solver_status
            r[i + 1] = d.solver_iterations
            r[i + 2] = d.e_y_m
            r[i + 3] = d.e_phi_rad
            r[i + 4] = d.yaw_rate_ref_rad_s
            r[i + 5] = d.s_m
            r[i + 6 : i + 10] = d.steer_target_rad
            r[i + 10 : i + 14] = d.slip_angle_rad
            self._fallbacks.append(d.fallback)
            self._faults.append(d.sensor_faults)
            self._errors.append(d.errors)
            if d.polygons is not None:
                poly = np.asarray(d.polygons)
                k = poly.shape[1] if poly.ndim == 3 else -1
                if poly.shape != (4, k, 2) or k > MAX_POLYGON_VERTICES:
                    fits = False
                else:
                    has_poly = True
                    r[at["polygon_vertices"]] = k
                    i = at["polygons"]
                    r[i : i + 8 * k] = poly.reshape(-1)
            if not has_poly:
                r[at["polygon_vertices"]] = -1.0
        else:
            r[at["has_output"]] = 0.0
            self._fallbacks.append(None)
            self._faults.append(None)
            self._errors.append(None)
        cmd = result.commands
        if cmd is not None:
            r[at["has_commands"]] = 1.0
            i = at["torque_cmd_nm"]
            r[i : i + 4] = cmd.torque_nm
            r[i + 4 : i + 8] = cmd.steer_rad
        else:
            r[at["has_commands"]] = 0.0
        return (out is not None, has_poly, cmd is not None) if fits else None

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
        return row
